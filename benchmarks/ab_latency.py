"""Two commits side by side: fresh processes of each, taking turns, on the same model files.

A shared machine's speed drifts by 20-30 % over minutes (and ran 1.4x slower for an hour of
this session), so an absolute figure from one run says little about a change; the ratio of
two trees measured in turn does.  Each commit is checked out into a temporary git worktree
(its own ``src``, its own numba cache, warmed by one untimed process); then ``--runs``
rounds, each one fresh process per commit in alternating order, measure:

* ``load``: ``divroute.load(model)`` (wall; the import before it excluded);
* per method, the median wall time of 200 warm routes between seeded pairs (taut paths,
  after one untimed route).

The model files are built once by the current tree (``benchmarks/_maps.py``: the office at
k vertices, and the ROS depot), as ``latency.py`` builds them; both commits must read them.

Prints markdown and writes ``results/ab_latency.{md,json}``.

Usage::

    python benchmarks/ab_latency.py OLD [NEW] [--vertices 200000] [--runs 4]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(HERE))

RESULTS = HERE / "results"
METHODS = ("graph", "mesh", "descent", "optimal")

_CHILD = r"""
import json, sys, time
import numpy as np
import divroute
from divroute import gallery
t0 = time.perf_counter()
p = divroute.load(sys.argv[1])
out = {"load": time.perf_counter() - t0}
pts = gallery.points_inside(p.domain, 400, seed=0)
for m in sys.argv[2].split(","):
    p.route(pts[0], pts[1], method=m)
    ts = []
    for i in range(200):
        s = time.perf_counter()
        p.route(pts[2 * i], pts[2 * i + 1], method=m)
        ts.append(time.perf_counter() - s)
    out[m] = float(np.median(ts))
print(json.dumps(out))
"""


def git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True,
                          check=True).stdout.strip()


def child(src: Path, model: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    out = subprocess.run([sys.executable, "-c", _CHILD, str(model), ",".join(METHODS)],
                         capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def build_models(folder: Path, k: int) -> dict[str, Path]:
    import _maps

    import divroute
    from divroute.maps import resolve_domain

    out = {}
    for name in ("office", "depot"):
        dom = resolve_domain(_maps.make(name, folder))
        coords = 30 if len(dom.holes) + 1 <= 30 else None
        path = folder / f"{name}.npz"
        divroute.build(dom, vertices=k, coords=coords, sites=400).save(path)
        out[name] = path
    return out


def fmt(seconds: float) -> str:
    return f"{seconds * 1e3:.2f} ms" if seconds >= 1e-3 else f"{seconds * 1e6:.0f} us"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", help="a commit (hash, tag, HEAD~3)")
    ap.add_argument("new", nargs="?", default="HEAD")
    ap.add_argument("--vertices", type=int, default=200_000)
    ap.add_argument("--runs", type=int, default=4)
    args = ap.parse_args(argv)
    revs = {"old": git("rev-parse", "--short", args.old),
            "new": git("rev-parse", "--short", args.new)}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        trees = {}
        for which, rev in revs.items():
            trees[which] = tmp / which
            git("worktree", "add", "--detach", "-q", str(trees[which]), rev)
        try:
            models = build_models(tmp, args.vertices)
            rows: dict = {name: {"old": [], "new": []} for name in models}
            for name, model in models.items():
                for which in revs:  # untimed: bytecode and numba caches
                    child(trees[which] / "src", model)
                for r in range(args.runs):
                    for which in (("old", "new") if r % 2 == 0 else ("new", "old")):
                        rows[name][which].append(child(trees[which] / "src", model))
                        print(name, which, rows[name][which][-1], file=sys.stderr, flush=True)
        finally:
            for tree in trees.values():
                git("worktree", "remove", "--force", str(tree))
    result = {"machine": {"cores": os.cpu_count(), "python": platform.python_version(),
                          "numpy": np.__version__},
              "old": revs["old"], "new": revs["new"], "vertices": args.vertices,
              "runs": args.runs, "models": {}}
    lines = [f"# Latency, two commits side by side: {revs['old']} (old) and {revs['new']} "
             "(new)", "",
             f"Machine: {os.cpu_count()} cores, Python {platform.python_version()}, numpy "
             f"{np.__version__}. k = {args.vertices:,} target vertices, 400 sites. {args.runs} "
             "rounds of one fresh process per commit, in alternating order; load: "
             "`divroute.load` wall; routes: the median wall time of 200 warm routes between "
             "seeded pairs (taut), then the median over the rounds. new / old < 1: faster.",
             ""]
    for name, by in rows.items():
        lines += [f"## {name}", "", "| what | old | new | new / old |", "|---|---|---|---|"]
        result["models"][name] = {}
        for key in ("load", *METHODS):
            o = float(np.median([r[key] for r in by["old"]]))
            n = float(np.median([r[key] for r in by["new"]]))
            result["models"][name][key] = {"old_s": o, "new_s": n, "ratio": n / o}
            lines.append(f"| {key} | {fmt(o)} | {fmt(n)} | {n / o:.2f} |")
        lines.append("")
    text = "\n".join(lines)
    print(text)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "ab_latency.md").write_text(text)
    (RESULTS / "ab_latency.json").write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
