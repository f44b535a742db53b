"""Latency as a user meets it (issue 13): a fresh process, ``import divroute``, ``load``, the
first route of each method, then warm medians; and the wall time of ``divroute route``.

For each model (built once at k vertices with a routing graph of m sites and saved; the
office and a ROS map of our own making, ``benchmarks/_maps.py``), every row is measured in
new Python processes (``--runs`` of them, medians reported):

* ``import``: ``import divroute``;
* ``load``: ``divroute.load(model)``;
* ``first <method>``: the wall time of the first ``route`` call of that method right after
  the load (a process per method), and the ``seconds`` it reports;
* ``warm <method>``: after that first call, 200 routes between seeded pairs, the median and
  p95 of their wall time and of their ``seconds`` (taut paths, the default);
* ``divroute route``: the command's wall time for one route per method, from the shell.

Prints markdown and writes ``results/latency.{md,json}``.

Usage::

    python benchmarks/latency.py [--vertices 200000] [--runs 3] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src"
sys.path.insert(0, str(SRC))
sys.path.insert(0, str(HERE))

RESULTS = HERE / "results"
METHODS = ("mesh", "graph", "descent", "optimal", "astar")

# One fresh process: import, load, the first route of one method, then warm routes.
_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import divroute
t1 = time.perf_counter()
p = divroute.load(sys.argv[1])
t2 = time.perf_counter()
method, n = sys.argv[2], int(sys.argv[3])
pts = json.loads(sys.argv[4])
r = p.route(pts[0], pts[1], method=method)
t3 = time.perf_counter()
out = {"import": t1 - t0, "load": t2 - t1, "first_wall": t3 - t2, "first_seconds": r.seconds,
       "first_reached": r.reached, "wall": [], "seconds": []}
for i in range(n):
    a, b = pts[2 * (i % (len(pts) // 2))], pts[2 * (i % (len(pts) // 2)) + 1]
    s = time.perf_counter()
    r = p.route(a, b, method=method)
    out["wall"].append(time.perf_counter() - s)
    out["seconds"].append(r.seconds)
print(json.dumps(out))
"""


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(SRC) + os.pathsep + env.get("PYTHONPATH", "")
    # As a user's Python: bytecode cached (a pip install writes it; the untimed first process
    # per method writes it here), not recompiled from source in every process.
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def child(model, method, n, pts):
    out = subprocess.run([sys.executable, "-c", _CHILD, str(model), method, str(n),
                          json.dumps(np.asarray(pts).tolist())], capture_output=True,
                         text=True, env=_env(), check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def cli_wall(model, method, a, b):
    exe = Path(sys.executable).with_name("divroute")
    cmd = ([str(exe)] if exe.exists() else [sys.executable, "-m", "divroute.cli"])
    t0 = time.perf_counter()
    subprocess.run(cmd + ["route", str(model), "--from", str(a[0]), str(a[1]), "--to",
                          str(b[0]), str(b[1]), "--method", method], capture_output=True,
                   text=True, env=_env(), check=False)
    return time.perf_counter() - t0


def med(v):
    return float(np.median(v))


def model_rows(name, k, m, runs, pairs, folder):
    import _maps

    import divroute
    from divroute import gallery
    from divroute.maps import resolve_domain

    dom = resolve_domain(_maps.make(name, folder))
    coords = 30 if len(dom.holes) + 1 <= 30 else None
    p = divroute.build(dom, vertices=k, coords=coords, sites=m)
    path = Path(folder) / f"{name}.npz"
    p.save(path)
    pts = gallery.points_inside(p.domain, 2 * pairs, seed=0)
    out = {"model": name, "k": p.n_vertices, "m": m, "file_mb": path.stat().st_size / 2**20,
           "methods": {}}
    del p
    # One untimed process first, per method: numba's on-disk cache then holds every kernel,
    # as it does after a user's first run (the first process after a code change compiles,
    # which made the first row's load 0.5-1.2 s longer than the same load in the others).
    for method in METHODS:
        child(path, method, 2, pts)
    # The processes of all methods take turns (mesh, graph, ..., mesh, graph, ...), so every
    # row samples the same minutes of a shared machine whose speed drifts by 20-30 %.
    runs_of = {method: [] for method in METHODS}
    cli_of = {method: [] for method in METHODS}
    for _ in range(runs):
        for method in METHODS:
            runs_of[method].append(child(path, method, pairs, pts))
            cli_of[method].append(cli_wall(path, method, pts[0], pts[1]))
    for method in METHODS:
        rows, cli = runs_of[method], cli_of[method]
        wall = np.concatenate([r["wall"] for r in rows])
        secs = np.concatenate([r["seconds"] for r in rows])
        out["methods"][method] = {
            "import_s": med([r["import"] for r in rows]),
            "load_s": med([r["load"] for r in rows]),
            "first_wall_s": med([r["first_wall"] for r in rows]),
            "first_seconds": med([r["first_seconds"] for r in rows]),
            "load_plus_first_s": med([r["load"] + r["first_wall"] for r in rows]),
            "warm_wall_median_s": med(wall), "warm_wall_p95_s": float(np.percentile(wall, 95)),
            "warm_seconds_median": med(secs),
            "warm_seconds_p95": float(np.percentile(secs, 95)),
            "cli_wall_s": med(cli),
        }
        q = out["methods"][method]
        print(f"{name} {method}: load {q['load_s']:.3f} s, first {q['first_wall_s'] * 1e3:.1f} "
              f"ms, warm {q['warm_wall_median_s'] * 1e6:.0f} us, cli {q['cli_wall_s']:.2f} s",
              flush=True)
    return out


TARGETS = {  # issue 13's table, in seconds
    "load + first mesh route": ("mesh", "load_plus_first_s", 1.0),
    "first mesh route after load": ("mesh", "first_wall_s", 0.05),
    "first graph route after load": ("graph", "first_wall_s", 0.05),
    "first descent route after load": ("descent", "first_wall_s", 0.05),
    "graph route, taut (warm wall median)": ("graph", "warm_wall_median_s", 50e-6),
    "mesh route (warm wall median)": ("mesh", "warm_wall_median_s", 0.3e-3),
    "descent route (warm wall median)": ("descent", "warm_wall_median_s", 5e-3),
    "divroute route wall time (mesh)": ("mesh", "cli_wall_s", 2.0),
}


def fmt_s(x):
    return f"{x * 1e6:.0f} us" if x < 1e-3 else f"{x * 1e3:.1f} ms" if x < 1 else f"{x:.2f} s"


def markdown(result):
    mach = result["machine"]
    out = ["# Latency as a user meets it", "",
           f"Machine: {mach['cores']} cores, Python {mach['python']}, numpy {mach['numpy']}. "
           f"Every figure from fresh processes ({result['runs']} per row, medians; the methods' "
           "processes take turns): import, "
           "load, the first route of the method right after the load (wall, and the "
           "`seconds` it reports), then warm routes between seeded pairs (wall and "
           f"`seconds`, {result['pairs']} per process, taut paths). CLI: `divroute route` "
           "wall time from the shell, one route. Bytecode cached, as after a pip install "
           "(`PYTHONDONTWRITEBYTECODE` is cleared for the children).", ""]
    for d in result["models"]:
        out += [f"## {d['model']} (k = {d['k']:,}, m = {d['m']} sites, file "
                f"{d['file_mb']:.1f} MiB)", "",
                "| method | import | load | first route (wall) | first route (seconds) | "
                "load + first | warm wall median (p95) | warm seconds median | CLI wall |",
                "|---|---|---|---|---|---|---|---|---|"]
        for method, q in d["methods"].items():
            out.append(f"| {method} | {fmt_s(q['import_s'])} | {fmt_s(q['load_s'])} | "
                       f"{fmt_s(q['first_wall_s'])} | {fmt_s(q['first_seconds'])} | "
                       f"{fmt_s(q['load_plus_first_s'])} | {fmt_s(q['warm_wall_median_s'])} "
                       f"({fmt_s(q['warm_wall_p95_s'])}) | {fmt_s(q['warm_seconds_median'])} "
                       f"| {fmt_s(q['cli_wall_s'])} |")
        m = d["methods"]
        ratio = m["optimal"]["warm_wall_median_s"] / m["graph"]["warm_wall_median_s"]
        out += ["", f"* graph route vs optimal (warm wall medians): {ratio:.1f}x faster", ""]
    out += ["## Targets", "", "| target | limit | " + " | ".join(
        d["model"] for d in result["models"]) + " |",
        "|---|---|" + "---|" * len(result["models"])]
    for label, (method, key, limit) in TARGETS.items():
        cells = []
        for d in result["models"]:
            v = d["methods"][method][key]
            cells.append(f"{fmt_s(v)} {'met' if v <= limit else 'MISSED'}")
        out.append(f"| {label} | {fmt_s(limit)} | " + " | ".join(cells) + " |")
    out.append("")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vertices", type=int, default=200_000)
    ap.add_argument("--sites", type=int, default=400)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--pairs", type=int, default=200)
    ap.add_argument("--models", nargs="+", default=["office", "depot"])
    ap.add_argument("--quick", action="store_true", help="a small mesh, one run")
    args = ap.parse_args(argv)
    suffix = ""
    if args.quick:
        args.vertices, args.sites, args.runs, args.pairs, suffix = 10_000, 100, 1, 20, "_quick"
    result = {"machine": {"cores": os.cpu_count(), "python": platform.python_version(),
                          "numpy": np.__version__},
              "vertices": args.vertices, "runs": args.runs, "pairs": args.pairs,
              "models": []}
    with tempfile.TemporaryDirectory() as folder:
        for name in args.models:
            result["models"].append(model_rows(name, args.vertices, args.sites, args.runs,
                                               args.pairs, folder))
    md = markdown(result)
    print()
    print(md)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"latency{suffix}.json").write_text(json.dumps(result, indent=2) + "\n")
    (RESULTS / f"latency{suffix}.md").write_text(md)


if __name__ == "__main__":
    main()
