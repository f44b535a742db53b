"""Benchmark suites on a Dask cluster (issue 16): ``divroute scen`` over many maps with 1 and
2 worker processes on this 2-core machine, wall time and speed-up.

The maps are made here from seeds (``benchmarks/_clutter.py``, no downloads): random blocked
cells at 10 / 20 / 30 %, mazes with corridors 4 and 8 cells wide, and rooms, each at 64^2 and
128^2 cells, 12 maps in all, written as Moving AI ``.map`` files with a ``.scen`` of
``--scenarios`` seeded problems each (start and goal in the largest component; the optimum
is the octile distance, diagonals sqrt 2 and no corner cutting, by Dijkstra on the grid
graph).  Each configuration runs :func:`divroute.batch.run_batch` over all of them, into a
results file of its own, on a ``LocalCluster`` of N worker processes (one thread each;
Dask sets ``OMP_NUM_THREADS=1`` and its kin in them): the same code and the same per-map
tasks, only N differs.  The order is ABBA (1, 2, 2, 1 workers) against drift on a shared
machine; each configuration's wall time is the mean of its two runs, from submitting the
first task to the last line written, the cluster's start and stop included (reported apart
too).  The per-map task seconds (build and routes, as measured inside the worker) add up to
the work, so work / (N x wall) is the share of the N workers' time spent on maps.  The rows
of every run are checked equal (all fields but the query times) and each scenario once.

Prints markdown and writes ``results/batch.{md,json}`` (``--out`` elsewhere).

Usage::

    python benchmarks/batch.py                 # 12 maps, k = 20k, 40 scenarios a map
    python benchmarks/batch.py --quick         # 3 maps of 64^2, k = 5k: a smoke run
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.sparse.csgraph import connected_components, dijkstra

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE))

import _clutter  # noqa: E402

from divroute.maps.movingai import octile_graph  # noqa: E402

RESULTS = HERE / "results"
FAMILIES = ("random10", "random20", "random30", "maze4", "maze8", "rooms")
SIZES = (64, 128)
ORDER = (1, 2, 2, 1)


def write_suite(folder: Path, families, sizes, scenarios: int, seed: int) -> list[Path]:
    """The maps as Moving AI files, each with NAME.map.scen beside it."""
    rng = np.random.default_rng(seed)
    paths = []
    for fam in families:
        for size in sizes:
            free = _clutter.grid(fam, size)
            name = f"{fam}-{size}.map"
            H, W = free.shape
            grid = "\n".join("".join("." if f else "@" for f in row) for row in free)
            (folder / name).write_text(f"type octile\nheight {H}\nwidth {W}\nmap\n{grid}\n")
            G = octile_graph(free)
            cells = np.flatnonzero(free.ravel())
            _, lab = connected_components(G, directed=False)
            cells = cells[lab[cells] == np.bincount(lab[cells]).argmax()]
            pairs = np.array([rng.choice(cells, 2, replace=False) for _ in range(scenarios)])
            D = dijkstra(G, directed=False, indices=pairs[:, 0])
            lines = ["version 1"]
            for k, (s, g) in enumerate(pairs):
                d = float(D[k, g])
                lines.append(f"{int(d // 16)}\t{name}\t{W}\t{H}\t{s % W}\t{s // W}\t{g % W}\t"
                             f"{g // W}\t{d:.8f}")
            (folder / f"{name}.scen").write_text("\n".join(lines) + "\n")
            paths.append(folder / name)
    return paths


def strip(rows) -> list:
    return sorted(tuple((k, v) for k, v in r.items() if k != "ms") for r in rows)


def cluster_overhead(workers: int) -> float:
    """Seconds to start and stop a LocalCluster of this many workers, with no task."""
    import logging

    import distributed

    t0 = time.perf_counter()
    with distributed.LocalCluster(n_workers=workers, processes=True, threads_per_worker=1,
                                  host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                  silence_logs=logging.ERROR) as cl, \
            distributed.Client(cl, set_as_default=False) as c:
        c.wait_for_workers(workers)
    return time.perf_counter() - t0


def markdown(res: dict) -> str:
    m, cfg = res["machine"], res["config"]
    one, two = res["summary"]["1"], res["summary"]["2"]
    lines = [
        "# Benchmark suites on a Dask cluster: 1 vs 2 worker processes",
        "",
        f"Machine: {m['cores']} cores, {m['memory_gb']:.0f} GB, Python {m['python']}, "
        f"numpy {m['numpy']}, dask {m['dask']}; load average {m['load_before']} before the "
        f"run. **This machine is shared with other jobs** (another benchmark ran in the "
        f"background through most of the day): the last column gives the 1-minute load "
        f"after each run, this run's own processes included, so a second worker can only "
        f"help while a core is free. The runs were interleaved ABBA (workers "
        f"{', '.join(map(str, ORDER))}) and the speed-up is of their means.",
        "",
        f"{len(res['maps'])} generated maps ({', '.join(cfg['families'])} at "
        f"{' and '.join(f'{s}^2' for s in cfg['sizes'])} cells), {cfg['scenarios']} "
        f"scenarios each ({res['scenarios']:,} in all), method {cfg['method']}, "
        f"k = {cfg['vertices']:,} target vertices a map, {cfg['sites']} sites. One task per "
        f"map (build, then its scenarios) on a LocalCluster of N processes x 1 thread on "
        f"127.0.0.1; one JSON line per scenario written by the client, a whole map at a time.",
        "",
        "| workers | runs: wall s | mean wall s | cluster start+stop s | work s (sum of "
        "tasks) | their CPU s | work / (N x wall) | speed-up | 1-min load after each run |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for n, s in (("1", one), ("2", two)):
        loads = [r["load_after"] for r in res["runs"] if str(r["workers"]) == n]
        lines.append(
            f"| {n} | {', '.join(f'{w:.1f}' for w in s['walls'])} | {s['wall']:.1f} | "
            f"{s['overhead']:.1f} | {s['work']:.1f} | {s['cpu']:.1f} | {s['busy']:.0%} | "
            f"{one['wall'] / s['wall']:.2f}x | {', '.join(f'{v:.2f}' for v in loads)} |")
    lines += [
        "",
        f"Results of all {len(ORDER)} runs identical (every field but the query times), "
        f"each scenario once: **{'yes' if res['identical'] else 'NO'}**. Per-map task "
        f"seconds (1 worker, mean of its runs): "
        + ", ".join(f"{k} {v:.1f}" for k, v in res["task_seconds_1"].items()) + ".",
        "",
        "The tasks' CPU seconds are the same work in both configurations; where their "
        "wall seconds grow with 2 workers beyond it, the two worker processes waited for a "
        "core (the load column: other jobs held the cores) or for memory bandwidth. The "
        "speed-up is what a user sees.",
    ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    import dask

    from divroute.batch import pair_maps, run_batch

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", type=int, default=40)
    ap.add_argument("--vertices", type=int, default=20_000)
    ap.add_argument("--sites", type=int, default=200)
    ap.add_argument("--method", default="graph")
    ap.add_argument("--seed", type=int, default=16)
    ap.add_argument("--quick", action="store_true", help="3 maps of 64^2, k = 5k")
    ap.add_argument("--out", type=Path, default=None, help="results stem (default "
                    "results/batch; --quick: /tmp/batch_quick)")
    args = ap.parse_args(argv)
    families, sizes = FAMILIES, SIZES
    if args.quick:
        families, sizes, args.vertices, args.scenarios = FAMILIES[::2][:4], (64,), 5000, 10
    out_stem = args.out or (Path("/tmp/batch_quick") if args.quick else RESULTS / "batch")
    cfg = {"families": list(families), "sizes": list(sizes), "scenarios": args.scenarios,
           "vertices": args.vertices, "sites": args.sites, "method": args.method,
           "seed": args.seed}
    build = {"vertices": args.vertices, "sites": args.sites}
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 1e9
    res = {"machine": {"cores": os.cpu_count(), "memory_gb": mem,
                       "python": platform.python_version(), "numpy": np.__version__,
                       "dask": dask.__version__,
                       "load_before": " ".join(f"{v:.2f}" for v in os.getloadavg())},
           "config": cfg, "runs": []}
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        write_suite(folder, families, sizes, args.scenarios, args.seed)
        pairs = pair_maps([folder])
        res["maps"] = [p.name for p in pairs]
        res["scenarios"] = sum(p.scenarios for p in pairs)
        # Compile the numba kernels into their on-disk cache once, untimed, so that no
        # configuration pays for it and every worker loads them alike.
        run_batch(pairs[:1], None, method=args.method, build_options=build)
        reference = None
        identical = True
        for k, n in enumerate(ORDER):
            out = folder / f"run{k}-w{n}.jsonl"
            rep = run_batch(pairs, out, method=args.method, workers=n, build_options=build)
            rows = [json.loads(x) for x in out.read_text().splitlines()]
            keys = {(r["map"], r["index"], r["method"]) for r in rows}
            ok = not rep["failed"] and len(keys) == len(rows) == res["scenarios"]
            s = strip(rows)
            reference = s if reference is None else reference
            identical &= ok and s == reference
            res["runs"].append({"workers": n, "wall": rep["seconds"],
                                "work": sum(rep["task_seconds"].values()),
                                "cpu": sum(rep["task_cpu_seconds"].values()),
                                "task_seconds": rep["task_seconds"],
                                "processes": len(set(rep["pids"].values())),
                                "failed": rep["failed"], "load_after": os.getloadavg()[0]})
            print(f"run {k}: {n} worker(s), {rep['seconds']:.1f} s wall, work "
                  f"{res['runs'][-1]['work']:.1f} s, {len(rows)} rows", file=sys.stderr,
                  flush=True)
        res["identical"] = bool(identical)
    res["summary"] = {}
    for n in (1, 2):
        runs = [r for r in res["runs"] if r["workers"] == n]
        res["summary"][str(n)] = {
            "walls": [r["wall"] for r in runs], "wall": statistics.mean(r["wall"] for r in runs),
            "work": statistics.mean(r["work"] for r in runs),
            "cpu": statistics.mean(r["cpu"] for r in runs),
            "overhead": cluster_overhead(n)}
        s = res["summary"][str(n)]
        s["busy"] = s["work"] / (n * s["wall"])
    res["summary"]["speedup"] = res["summary"]["1"]["wall"] / res["summary"]["2"]["wall"]
    ones = [r["task_seconds"] for r in res["runs"] if r["workers"] == 1]
    res["task_seconds_1"] = {k: statistics.mean(t[k] for t in ones) for k in ones[0]}
    md = markdown(res)
    print(md)
    out_stem.parent.mkdir(parents=True, exist_ok=True)
    Path(f"{out_stem}.json").write_text(json.dumps(res, indent=2) + "\n")
    Path(f"{out_stem}.md").write_text(md)


if __name__ == "__main__":
    main()
