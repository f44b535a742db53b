"""2 threads vs 1 thread (and 2 processes vs 1) doing the same work: do numba and BLAS
release the GIL?  (The README's table in "Planning service and interactive page".)

Each kind of work runs n items on 1 thread, then split over 2 threads, and the same in 1
and 2 processes, interleaved 7 times (the machine is shared and noisy): the speed-up is
2 x t(1) / t(2), median with its range; "busy cores" is the process's CPU time over the wall
time with 2 threads (1.0: the GIL held).  BLAS limited to one thread.  Office at k vertices
(default 200,000), built once into the system's temp directory.  Writes
``results/gil.json``.  Machine: 2 cores.

Usage::

    python benchmarks/gil.py [k]
"""

import json
import multiprocessing as mp
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits


def _k(argv) -> int:
    """The one argument, k; ``--help`` prints the usage (the module's docstring)."""
    if len(argv) > 1 and argv[1] in ("-h", "--help"):
        print(__doc__)
        sys.exit(0)
    if len(argv) > 1 and not argv[1].isdigit():
        sys.exit(f"usage: python benchmarks/gil.py [k]  (k: mesh vertices, got {argv[1]!r})")
    return int(argv[1]) if len(argv) > 1 else 200_000


K = _k(sys.argv)
MODEL = Path(tempfile.gettempdir()) / f"divroute-gil-office{K}.npz"
RESULTS = Path(__file__).resolve().parent / "results"
P = None
PAIRS = None


def setup():
    global P, PAIRS

    import divroute
    from divroute import gallery

    P = divroute.load(MODEL)
    pts = gallery.points_inside(P.domain, 800, seed=3)
    PAIRS = [(tuple(pts[2 * i]), tuple(pts[2 * i + 1])) for i in range(400)]


def toy_kernel():
    from divroute._jit import njit

    @njit
    def spin(n):
        s = 0.0
        for i in range(n):
            s += (i % 7) * 0.5
        return s

    spin(10)
    return spin


def job(kind, items):
    if kind == "python loop":
        n = 0
        for _ in range(items * 20000):
            n += 1
    elif kind == "numba nogil loop":
        f = toy_kernel()
        for _ in range(items):
            f(200_000)
    elif kind == "sgemm 384x384 (BLAS)":
        A = np.ones((384, 384), np.float32)
        for _ in range(items):
            A @ A
    elif kind == "sgemv k x 30 (BLAS)":
        T = np.ones((K, 30), np.float32)
        w = np.ones(30, np.float32)
        for _ in range(items):
            T @ w
    elif kind == "field":
        for _s, g in PAIRS[:items]:
            P.distance_field(g)
    else:
        for s, g in PAIRS[:items]:
            P.route(s, g, method=kind)


BUSY = []


def timed(kind, items, threads):
    ths = [threading.Thread(target=job, args=(kind, items)) for _ in range(threads)]
    t0 = time.perf_counter()
    c0 = time.process_time()
    for t in ths:
        t.start()
    for t in ths:
        t.join()
    wall = time.perf_counter() - t0
    if threads == 2:
        BUSY.append((time.process_time() - c0) / wall)  # cores this process kept busy
    return wall


def proc_main(kind, items, up, down):
    with threadpool_limits(limits=1):
        if kind not in (
            "python loop",
            "numba nogil loop",
            "sgemm 384x384 (BLAS)",
            "sgemv k x 30 (BLAS)",
        ):
            setup()
            job(kind, 5)
        elif kind == "numba nogil loop":
            toy_kernel()
        up.put("ready")
        down.get()  # start together
        t0 = time.perf_counter()
        job(kind, items)
        up.put(time.perf_counter() - t0)


def procs(kind, items, n):
    ctx = mp.get_context("fork")
    qs = [(ctx.Queue(), ctx.Queue()) for _ in range(n)]
    ps = [ctx.Process(target=proc_main, args=(kind, items, up, down)) for up, down in qs]
    for p in ps:
        p.start()
    for up, _ in qs:
        assert up.get() == "ready"
    for _, down in qs:
        down.put("go")
    res = [up.get() for up, _ in qs]
    for p in ps:
        p.join()
    return max(res)


if __name__ == "__main__":
    import os

    if not MODEL.exists():
        import divroute

        divroute.build("office", vertices=K, sites=400).save(MODEL)
    setup()
    plan = [
        ("python loop", 60),
        ("numba nogil loop", 100),
        ("sgemm 384x384 (BLAS)", 150),
        ("sgemv k x 30 (BLAS)", 100),
        ("mesh", 200),
        ("descent", 100),
        ("graph", 400),
        ("astar", 40),
        ("field", 100),
    ]
    out = {}
    REPS = 7
    with threadpool_limits(limits=1):
        for kind, n in plan:
            job(kind, 3)
            rt, rp, t1s = [], [], []
            BUSY.clear()
            for _ in range(REPS):  # interleaved: the machine is noisy
                t1 = timed(kind, n, 1)
                t2 = timed(kind, n, 2)
                p1 = procs(kind, n, 1)
                p2 = procs(kind, n, 2)
                rt.append(2 * t1 / t2)
                rp.append(2 * p1 / p2)
                t1s.append(t1)
            out[kind] = {
                "ms per item (1 thread)": float(np.median(t1s)) / n * 1e3,
                "threads speed-up": float(np.median(rt)),
                "processes speed-up": float(np.median(rp)),
                "threads all": rt,
                "processes all": rp,
                "busy cores (2 threads)": float(np.median(BUSY)),
            }
            print(
                f"{kind:24s} {np.median(t1s) / n * 1e3:8.3f} ms/item  2 threads: "
            f"{np.median(rt):.2f}x [{min(rt):.2f}-{max(rt):.2f}] busy {np.median(BUSY):.2f} "
            f"cores  2 processes: {np.median(rp):.2f}x [{min(rp):.2f}-{max(rp):.2f}]",
            flush=True,
            )
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "gil.json").write_text(
        json.dumps({"machine": {"cores": os.cpu_count()}, "vertices": K, "work": out}, indent=1)
    )
