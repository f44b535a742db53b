"""What grouping small obstacles into shared coordinates (partition rule "clusters") does to
the field and the routes, against a coordinate for every obstacle (rule "uniform" with
n = loops + 20, the default before issue 14).

For each map, both models are built at the same k: n, build seconds, the coordinates'
memory; then, on sampled targets, the discrete local minima of ``d_f(target, .)`` other than
the target's own (Theorem 1's counterpart: ideally 0); then seeded routes for mesh, descent
and graph: arrival, escapes (``stuck``) per route, raw and taut length over the exact
optimum (Polyanya), median milliseconds (``seconds``, warm).  Maps: random blocked cells at
10 % and 20 % and the 1,000-hole polygon map of benchmarks/_clutter.py.

Prints markdown and writes ``results/grouping.{md,json}``.  Machine: 2 cores.

Usage::

    python benchmarks/grouping.py [--size 128] [--vertices 60000] [--pairs 100] [--targets 12]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE))

import _clutter  # noqa: E402

import divroute  # noqa: E402
from divroute.maps.raster import grid_to_domain  # noqa: E402

RESULTS = HERE / "results"
METHODS = ("mesh", "descent", "graph")


def measure(dom, rule, k, pairs, targets, sites, seed=0):
    coords = len(dom.loops) + 20 if rule == "uniform" else 100
    t0 = time.perf_counter()
    p = divroute.build(dom, vertices=k, coords=coords, partition=rule, sites=sites)
    build = time.perf_counter() - t0
    inner = np.flatnonzero(~p.mesh.is_boundary)
    rng = np.random.default_rng(seed)
    # Minima other than the target's own vertex, for targets at interior vertices.
    extra = []
    for v in rng.choice(inner, targets, replace=False):
        cp = p.critical_points(p.mesh.vertices[v])
        extra.append(int(len(np.setdiff1d(cp.minima, [v]))))
    V = p.mesh.vertices[inner]
    rows = {m: [] for m in METHODS}
    for _ in range(pairs):
        a, b = V[rng.integers(len(V), size=2)]
        best = p.route(a, b, method="optimal").length
        for m in METHODS:
            r = p.route(a, b, method=m)
            rows[m].append((r.reached, r.stuck, r.raw_length / best, r.length / best,
                            r.seconds))
    out = {"rule": rule, "n": p.n_coords, "k": p.n_vertices, "loops": len(dom.loops),
           "build_s": build, "coords_mib": p.coordinates.nbytes / 2**20,
           "graph": {key: p.graph.stats[key] for key in ("m", "tied_rows",
                                                         "augmented_edges", "max_degree")},
           "extra_minima_median": float(np.median(extra)),
           "extra_minima_max": int(max(extra)), "methods": {}}
    for m, v in rows.items():
        a = np.array(v, dtype=float)
        out["methods"][m] = {"arrived": float(a[:, 0].mean()), "stuck_mean": float(a[:, 1].mean()),
                             "raw_median": float(np.median(a[:, 2])),
                             "taut_median": float(np.median(a[:, 3])),
                             "taut_p95": float(np.percentile(a[:, 3], 95)),
                             "ms_median": float(np.median(a[:, 4]) * 1e3)}
    return out


def markdown(result):
    mach = result["machine"]
    out = ["# Grouped coordinates (rule \"clusters\") against one per obstacle", "",
           f"Machine: {mach['cores']} cores, Python {mach['python']}, numpy {mach['numpy']}. "
           f"k = {result['vertices']:,} target vertices, KL, box basis, {result['sites']} sites, "
           f"{result['pairs']} seeded pairs, {result['targets']} sampled targets for the "
           "minima. Ratios: length over the exact optimum (medians; taut p95 in brackets). "
           "ms: the route's `seconds`, warm, median.", "",
           "| map | loops | rule | n | build s | coords MiB | extra minima median (max) | "
           "graph sites (rows with a tie of d_f) | method | arrived | escapes / route | "
           "raw / opt | "
           "taut / opt | ms |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, runs in result["maps"].items():
        for r in runs:
            for m, q in r["methods"].items():
                out.append(
                    f"| {name} | {r['loops']} | {r['rule']} | {r['n']} | {r['build_s']:.1f} | "
                    f"{r['coords_mib']:.0f} | {r['extra_minima_median']:.0f} "
                    f"({r['extra_minima_max']}) | {r['graph']['m']} "
                    f"({r['graph']['tied_rows']}) | {m} | {q['arrived']:.0%} | "
                    f"{q['stuck_mean']:.1f} | {q['raw_median']:.3f} | {q['taut_median']:.3f} "
                    f"({q['taut_p95']:.3f}) | {q['ms_median']:.2f} |")
    return "\n".join(out) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--vertices", type=int, default=60_000)
    ap.add_argument("--pairs", type=int, default=100)
    ap.add_argument("--targets", type=int, default=12)
    ap.add_argument("--sites", type=int, default=200)
    ap.add_argument("--out", default=str(RESULTS / "grouping"))
    args = ap.parse_args(argv)
    maps = {f"random10-{args.size}": grid_to_domain(_clutter.grid("random10", args.size)),
            f"random20-{args.size}": grid_to_domain(_clutter.grid("random20", args.size)),
            "polygons1000": _clutter.polygons(1000)}
    result = {"machine": {"cores": os.cpu_count(), "python": platform.python_version(),
                          "numpy": np.__version__}, "vertices": args.vertices,
              "pairs": args.pairs, "targets": args.targets, "sites": args.sites, "maps": {}}
    for name, dom in maps.items():
        result["maps"][name] = []
        for rule in ("uniform", "clusters"):
            r = measure(dom, rule, args.vertices, args.pairs, args.targets, args.sites)
            result["maps"][name].append(r)
            print(f"{name} {rule}: n={r['n']} build {r['build_s']:.1f} s, extra minima "
                  f"{r['extra_minima_median']:.0f}; " + ", ".join(
                      f"{m} {q['arrived']:.0%} taut {q['taut_median']:.3f}"
                      for m, q in r["methods"].items()), flush=True)
    md = markdown(result)
    print(md)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text(md)
    out.with_suffix(".json").write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
