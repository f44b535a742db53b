"""Taut paths (issue 12): raw and taut path lengths against the exact shortest path, and
what the tautening costs, side by side in one run.

For each domain (the gallery's office, holes3, holes5 and spiral, and maps of our own
making, ``benchmarks/_maps.py``: a ROS map, a Moving AI map, a warehouse hall and a comb),
one planner at k vertices with a routing graph of m sites; the same seeded pairs for every
method.  Per method: length / optimal of the raw and of the taut path (median, p95, max),
how often tautening was not applied, and warm route times (medians; every method is warmed
by one untimed route first).  The cost of tautening is measured twice: ``taut()`` alone on
the raw paths, and the median route time with ``taut=True`` minus the median with
``taut=False`` on the same pairs, interleaved, each going first on every other pair.

Prints markdown and writes ``results/taut.{md,json}`` (``taut_quick`` with ``--quick``).

Usage::

    python benchmarks/taut.py [--vertices 200000] [--pairs 200] [--quick]
    python benchmarks/taut.py --domains warehouse comb depot arena --vertices 100000 \\
        --pairs 60 --suffix _issue
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE))

import _maps  # noqa: E402

import divroute  # noqa: E402
from divroute import gallery  # noqa: E402
from divroute.maps import resolve_domain  # noqa: E402
from divroute.taut import taut  # noqa: E402

RESULTS = HERE / "results"
METHODS = ("mesh", "descent", "graph", "astar")


def pct(v, q):
    return float(np.percentile(np.asarray(v, float), q)) if len(v) else float("nan")


def coords_for(domain, n):
    """n, or the default rule where the domain has more loops than n can cover."""
    return n if len(domain.holes) + 1 <= n else None


def domain_rows(name, k, n, m, pairs, folder, seed=0):
    src = _maps.make(name, folder)
    dom = resolve_domain(src)
    t0 = time.perf_counter()
    p = divroute.build(dom, vertices=k, coords=coords_for(dom, n), sites=m)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    nav = p.navmesh()
    nav_s = time.perf_counter() - t0
    pts = gallery.points_inside(p.domain, 2 * pairs, seed=seed)
    starts, goals = pts[0::2], pts[1::2]
    p.route(starts[0], goals[0], method="optimal")
    opt, opt_t = [], []
    for s, g in zip(starts, goals):
        r = p.route(s, g, method="optimal")
        opt.append(r.length)
        opt_t.append(r.seconds)
    opt = np.asarray(opt)
    out = {"domain": name, "k": p.n_vertices, "n": p.n_coords, "m": m, "pairs": pairs,
           "holes": len(p.domain.holes), "build_s": build_s,
           "navmesh": {"triangles": int(len(nav.triangles)),
                       "vertices": int(len(nav.vertices)), "build_ms": nav_s * 1e3},
           "optimal_ms_median": pct(opt_t, 50) * 1e3, "optimal_ms_p95": pct(opt_t, 95) * 1e3,
           "methods": {}}
    for method in METHODS:
        p.route(starts[0], goals[0], method=method)  # warm: engines, JIT
        p.route(starts[0], goals[0], method=method, taut=False)
        raw, tight, t_taut, t_raw, cost, skipped, reached = [], [], [], [], [], 0, 0
        for i, (s, g) in enumerate(zip(starts, goals)):
            # Alternate which goes first: the second route of a pair finds the first one's
            # vertices in the CPU caches.
            if i % 2 == 0:
                r = p.route(s, g, method=method)
                r0 = p.route(s, g, method=method, taut=False)
            else:
                r0 = p.route(s, g, method=method, taut=False)
                r = p.route(s, g, method=method)
            t_taut.append(r.seconds)
            t_raw.append(r0.seconds)
            if not r.reached:
                continue
            reached += 1
            skipped += "taut" in r.info
            raw.append(r.raw_length / opt[i])
            tight.append(r.length / opt[i])
            t1 = time.perf_counter()
            taut(nav, r.raw_points)
            cost.append(time.perf_counter() - t1)
        out["methods"][method] = {
            "reached": reached / pairs, "taut_not_applied": int(skipped),
            "raw_ratio_median": pct(raw, 50), "raw_ratio_p95": pct(raw, 95),
            "raw_ratio_max": float(np.max(raw)) if raw else float("nan"),
            "taut_ratio_median": pct(tight, 50), "taut_ratio_p95": pct(tight, 95),
            "taut_ratio_max": float(np.max(tight)) if tight else float("nan"),
            "taut_below_optimal": int(np.sum(np.asarray(tight) < 1 - 1e-9)),
            "optimal_reached": float(np.mean(np.asarray(tight) <= 1 + 1e-9)) if tight else 0.0,
            "ms_taut_median": pct(t_taut, 50) * 1e3, "ms_raw_median": pct(t_raw, 50) * 1e3,
            "taut_us_median": pct(cost, 50) * 1e6, "taut_us_p95": pct(cost, 95) * 1e6,
            "route_added_us_median": (pct(t_taut, 50) - pct(t_raw, 50)) * 1e6,
        }
        q = out["methods"][method]
        print(f"{name} {method}: raw {q['raw_ratio_median']:.3f} ({q['raw_ratio_p95']:.3f}) "
              f"taut {q['taut_ratio_median']:.3f} ({q['taut_ratio_p95']:.3f}) "
              f"taut() {q['taut_us_median']:.1f} us", flush=True)
    return out


def markdown(result):
    mach = result["machine"]
    out = ["# Taut paths: raw and taut lengths against the exact shortest path", "",
           f"Machine: {mach['cores']} cores, Python {mach['python']}, numpy {mach['numpy']}. "
           f"k = {result['vertices']:,} target vertices, n = {result['coords']} (or the "
           "default rule, loops + 20, where a map has more loops), KL, m = "
           f"{result['sites']} sites. Same seeded pairs for every method. Ratios: length / "
           "optimal (the exact Euclidean shortest path), median (p95) [max]. Times: warm "
           "medians, each method warmed by one untimed route. taut(): the tautening alone on "
           "the raw paths; added: the median route time with taut minus the median without, same "
           "pairs, interleaved, each first on every other pair (without taut a route still "
           "traces its path through the navmesh, as the inside check).", "",
           "| domain | holes | k | navmesh triangles | method | raw / optimal | "
           "taut / optimal | at optimum | not applied | taut() us | added us | "
           "ms / route (taut) |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for d in result["domains"]:
        for method, q in d["methods"].items():
            out.append(
                f"| {d['domain']} | {d['holes']} | {d['k']:,} | {d['navmesh']['triangles']} "
                f"| {method} | {q['raw_ratio_median']:.3f} ({q['raw_ratio_p95']:.3f}) "
                f"[{q['raw_ratio_max']:.2f}] | {q['taut_ratio_median']:.3f} "
                f"({q['taut_ratio_p95']:.3f}) [{q['taut_ratio_max']:.2f}] | "
                f"{q['optimal_reached']:.0%} | {q['taut_not_applied']} | "
                f"{q['taut_us_median']:.1f} | {q['route_added_us_median']:.0f} | "
                f"{q['ms_taut_median']:.3f} |")
    out += ["", "| domain | optimal ms / query | graph ms / query | navmesh build ms | "
            "planner build s |", "|---|---|---|---|---|"]
    for d in result["domains"]:
        out.append(f"| {d['domain']} | {d['optimal_ms_median']:.3f} "
                   f"(p95 {d['optimal_ms_p95']:.2f}) | "
                   f"{d['methods']['graph']['ms_taut_median']:.3f} | "
                   f"{d['navmesh']['build_ms']:.1f} | {d['build_s']:.1f} |")
    t = result["targets"]
    out += ["", "## Targets (mesh, graph, descent)", "",
            f"* taut / optimal <= 1.01 at the median: {t['median']}",
            f"* taut / optimal <= 1.05 at p95: {t['p95']}",
            f"* tautening <= 20 us per route at the median: {t['cost']}", ""]
    return "\n".join(out)


def targets(rows):
    miss_med, miss_p95, miss_cost = [], [], []
    for d in rows:
        for method in ("mesh", "graph", "descent"):
            q = d["methods"][method]
            if not q["taut_ratio_median"] <= 1.01:
                miss_med.append(f"{d['domain']} {method} {q['taut_ratio_median']:.3f}")
            if not q["taut_ratio_p95"] <= 1.05:
                miss_p95.append(f"{d['domain']} {method} {q['taut_ratio_p95']:.3f}")
            if not q["taut_us_median"] <= 20:
                miss_cost.append(f"{d['domain']} {method} {q['taut_us_median']:.1f} us")
    say = lambda miss: "met everywhere" if not miss else "missed: " + ", ".join(miss)  # noqa
    return {"median": say(miss_med), "p95": say(miss_p95), "cost": say(miss_cost)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vertices", type=int, default=200_000)
    ap.add_argument("--coords", type=int, default=30)
    ap.add_argument("--sites", type=int, default=400)
    ap.add_argument("--pairs", type=int, default=200)
    ap.add_argument("--domains", nargs="+",
                    default=["office", "holes3", "holes5", "spiral", "depot", "arena",
                             "warehouse", "comb"])
    ap.add_argument("--suffix", default="")
    ap.add_argument("--quick", action="store_true", help="small meshes, few pairs")
    args = ap.parse_args(argv)
    if args.quick:
        args.vertices, args.pairs, args.sites = 10_000, 20, 100
        args.suffix = args.suffix or "_quick"
    result = {"machine": {"cores": os.cpu_count(), "python": platform.python_version(),
                          "numpy": np.__version__},
              "vertices": args.vertices, "coords": args.coords, "sites": args.sites,
              "domains": []}
    with tempfile.TemporaryDirectory() as folder:
        for name in args.domains:
            result["domains"].append(domain_rows(name, args.vertices, args.coords,
                                                 args.sites, args.pairs, Path(folder)))
    result["targets"] = targets(result["domains"])
    md = markdown(result)
    print()
    print(md)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"taut{args.suffix}.json").write_text(json.dumps(result, indent=2) + "\n")
    (RESULTS / f"taut{args.suffix}.md").write_text(md)


if __name__ == "__main__":
    main()
