"""Paths on the dense mesh at the paper's size: greedy mesh walks and continuous descent.

For every gallery domain at k = 200,000 and >= 200 seeded pairs: time per query and N (the
vertices evaluated) for ``mesh`` and ``descent``, side by side with the time of one fast
one-to-all field; the path length against the shortest path in the same mesh graph
(Dijkstra); then the stuck frequency as n and k vary, and the convergence of reduced-n paths
to the full-coordinate (CGH17) paths, as Hausdorff distances (Figs. 2 and 3).

Prints markdown and writes ``results/paths.{md,json}``.

Usage::

    python benchmarks/paths.py [--vertices 200000] [--pairs 200] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import shapely
from scipy.sparse.csgraph import dijkstra

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

import divroute  # noqa: E402
from divroute import gallery  # noqa: E402
from divroute.coordinates import HarmonicSolver, full_poisson_kernel  # noqa: E402
from divroute.descent import MeshDescent  # noqa: E402
from divroute.divergence import get_divergence  # noqa: E402
from divroute.query import Query, Workspace  # noqa: E402

RESULTS = HERE / "results"


def pct(values, q):
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else None


def nearest_vertex(planner, p):
    tri, W = planner.mesh.locate(np.asarray(p)[None])
    return int(planner.mesh.triangles[tri[0]][int(np.argmax(W[0]))])


def mesh_shortest(planner, s, g, cache):
    """Length of the shortest mesh-graph path between the vertices nearest s and g, plus the
    straight end legs (the same ends as our walks)."""
    vs, vg = nearest_vertex(planner, s), nearest_vertex(planner, g)
    if vs not in cache:
        cache[vs] = dijkstra(planner.mesh.adjacency, indices=vs)
    V = planner.mesh.vertices
    return float(cache[vs][vg] + np.linalg.norm(V[vs] - s) + np.linalg.norm(V[vg] - g))


def domain_rows(name, k, n, pairs, descent_pairs, seed=0):
    p = divroute.build(name, vertices=k, coords=n)
    pts = gallery.points_inside(p.domain, 2 * pairs, seed=seed)
    starts, goals = pts[0::2], pts[1::2]
    fe = p.field_evaluator()
    y = p.coordinates_at(goals[0])
    fe.field(y)
    field_s = statistics.median(_timed(lambda: fe.field(y)) for _ in range(21))
    for method in ("mesh", "descent"):
        p.route(starts[0], goals[0], method=method)  # JIT warm-up, not timed
    poly = p.domain.to_shapely().buffer(1e-9 * p.domain.diameter)
    shapely.prepare(poly)
    out = {"domain": name, "k": p.n_vertices, "n": p.n_coords, "field_s": field_s}
    cache = {}
    p.route(starts[0], goals[0], method="optimal")
    opt = [p.route(s, g, method="optimal").length
           for s, g in zip(starts[:max(pairs, descent_pairs)], goals)]
    for method, count in (("mesh", pairs), ("descent", descent_pairs)):
        t, N, stuck, ratio, reached, inside, raw, tight = [], [], [], [], [], [], [], []
        for i, (s, g) in enumerate(zip(starts[:count], goals[:count])):
            r = p.route(s, g, method=method)
            t.append(r.seconds)
            N.append(r.evaluated)
            stuck.append(r.stuck)
            reached.append(r.reached)
            inside.append(poly.covers(shapely.LineString(r.points)))
            ratio.append(r.raw_length / mesh_shortest(p, s, g, cache))
            raw.append(r.raw_length / opt[i])
            tight.append(r.length / opt[i])
        out[method] = {
            "pairs": count, "reached": float(np.mean(reached)), "inside": float(np.mean(inside)),
            "seconds_median": pct(t, 50), "seconds_p95": pct(t, 95),
            "N_median": pct(N, 50), "N_p95": pct(N, 95),
            "N_fraction_median": pct(N, 50) / p.n_vertices,
            "stuck_queries": int(np.count_nonzero(stuck)), "stuck_total": int(np.sum(stuck)),
            "length_ratio_median": pct(ratio, 50), "length_ratio_p95": pct(ratio, 95),
            "raw_ratio_median": pct(raw, 50), "raw_ratio_p95": pct(raw, 95),
            "taut_ratio_median": pct(tight, 50), "taut_ratio_p95": pct(tight, 95),
            "field_over_query": field_s / pct(t, 50),
        }
        cache.clear()
    return out


def _timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def stuck_grid(names, ks, ns, pairs, descent_pairs):
    rows = []
    for name in names:
        for k in ks:
            for n in ns:
                p = divroute.build(name, vertices=k, coords=n)
                pts = gallery.points_inside(p.domain, 2 * pairs, seed=7)
                row = {"domain": name, "k": p.n_vertices, "n": n}
                for method, count in (("mesh", pairs), ("descent", descent_pairs)):
                    st = [p.route(s, g, method=method).stuck
                          for s, g in zip(pts[0:2 * count:2], pts[1:2 * count:2])]
                    row[method] = {"pairs": count, "stuck_queries": int(np.count_nonzero(st)),
                                   "stuck_fraction": float(np.mean(np.asarray(st) > 0))}
                rows.append(row)
                print(f"stuck {name} k={k} n={n}: {row}", flush=True)
    return rows


def convergence(name, k, ns, sources_count=6, seed=3):
    """Hausdorff distance between reduced-n descent paths and full-coordinate paths."""
    base = divroute.build(name, vertices=k, coords=max(ns))
    solver = HarmonicSolver(base.mesh)
    K = full_poisson_kernel(solver).astype(np.float64)
    full = MeshDescent(base.mesh, K)
    pts = gallery.points_inside(base.domain, sources_count + 1, seed=seed)
    target, sources = pts[0], pts[1:]
    rows = []
    for div_name in ("kl", "hellinger"):
        div = get_divergence(div_name)
        ws = Workspace(base.n_vertices)
        full_paths = []
        for s in sources:
            q = Query.locate(base.mesh, K, s, target, div)
            full_paths.append(full.route_descent(q, ws).points)
        for n in ns:
            p = divroute.build(name, vertices=k, coords=n)
            hd = [shapely.hausdorff_distance(
                shapely.LineString(p.route(s, target, method="descent", taut=False,
                                           divergence=div_name).points),
                shapely.LineString(fp)) for s, fp in zip(sources, full_paths)]
            rows.append({"domain": name, "divergence": div_name, "n": n,
                         "full_n": int(K.shape[1]),
                         "hausdorff_median": float(np.median(hd)),
                         "hausdorff_max": float(np.max(hd)),
                         "relative_to_width": float(np.median(hd) / base.domain.width)})
            print(f"convergence {name} {div_name} n={n}: {rows[-1]}", flush=True)
    return rows


def trapped(name, k, n, sources=200, seed=3):
    """Fig. 1: sources whose continuous descent is trapped (needs an escape), per distance."""
    p = divroute.build(name, vertices=k, coords=n)
    pts = gallery.points_inside(p.domain, sources + 1, seed=seed)
    target, src = pts[0], pts[1:]
    out = {"domain": name, "k": p.n_vertices, "n": n, "sources": sources}
    for div in ("kl", "hellinger", "l2"):
        out[div] = int(sum(p.route(s, target, method="descent", divergence=div).stuck > 0
                           for s in src))
        minima = p.critical_points(target, divergence=div).minima
        out[f"{div}_far_minima"] = int(np.count_nonzero(
            np.linalg.norm(p.mesh.vertices[minima] - target, axis=1) > 0.1 * p.domain.width))
    print(f"trapped: {out}", flush=True)
    return out


def markdown(result):
    m = result["machine"]
    out = ["# Paths on the dense mesh", "",
           f"Machine: {m['cores']} cores, Python {m['python']}, numpy {m['numpy']}. "
           f"k = {result['vertices']:,} target vertices, n = {result['coords']}, KL. "
           "Medians (p95 in brackets), warm (each method warmed by one untimed route). "
           "raw / optimal and taut / optimal: the method's own path and the same path pulled "
           "taut (the default; ms / query includes it), over the exact Euclidean shortest "
           "path. raw / mesh: the raw path over the shortest path in the same mesh graph "
           "(Dijkstra). field = one fast one-to-all field.", "",
           "| domain | k | method | pairs | reached | inside | ms / query | N (fraction of k) | "
           "field / query | stuck queries | raw / optimal | taut / optimal | raw / mesh |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in result["domains"]:
        for method in ("mesh", "descent"):
            q = r[method]
            out.append(
                f"| {r['domain']} | {r['k']:,} | {method} | {q['pairs']} | {q['reached']:.0%} "
                f"| {q['inside']:.0%} | {q['seconds_median'] * 1e3:.2f} "
                f"({q['seconds_p95'] * 1e3:.1f}) | {q['N_median']:.0f} "
                f"({q['N_fraction_median']:.2%}) | {q['field_over_query']:.1f}x | "
                f"{q['stuck_queries']} | {q['raw_ratio_median']:.3f} "
                f"({q['raw_ratio_p95']:.3f}) | {q['taut_ratio_median']:.3f} "
                f"({q['taut_ratio_p95']:.3f}) | {q['length_ratio_median']:.3f} "
                f"({q['length_ratio_p95']:.3f}) |")
        out.append(f"| {r['domain']} | | one-to-all field | | | | "
                   f"{r['field_s'] * 1e3:.2f} | {r['k']:,} (100%) | 1x | | | | |")
    if result.get("stuck"):
        out += ["", "## Stuck frequency (queries needing an escape) as n and k vary", "",
                "| domain | k | n | mesh stuck | descent stuck |", "|---|---|---|---|---|"]
        for r in result["stuck"]:
            out.append(f"| {r['domain']} | {r['k']:,} | {r['n']} | "
                       f"{r['mesh']['stuck_queries']}/{r['mesh']['pairs']} | "
                       f"{r['descent']['stuck_queries']}/{r['descent']['pairs']} |")
    if result.get("convergence"):
        out += ["", "## Reduced paths converge to the full-coordinate paths (Figs. 2, 3)", "",
                "Hausdorff distance between the descent path with n reduced coordinates and "
                "the one with the full Poisson kernel (one coordinate per boundary vertex), "
                "same sources and target; raw paths (pulled taut, paths of one homotopy "
                "class are one path).", "",
                "| domain | divergence | n | full n | Hausdorff median | max | median / width |",
                "|---|---|---|---|---|---|---|"]
        for r in result["convergence"]:
            out.append(f"| {r['domain']} | {r['divergence']} | {r['n']} | {r['full_n']} | "
                       f"{r['hausdorff_median']:.4f} | {r['hausdorff_max']:.4f} | "
                       f"{r['relative_to_width']:.2%} |")
    if result.get("trapped"):
        out += ["", "## Trapped sources (Fig. 1): L2 against the f-divergences", "",
                "Sources (of 200) whose continuous descent to one target meets a local "
                "minimum and needs an escape; and the field's local minima farther than 10 % of "
                "the domain's width from the target.", "",
                "| domain | k | n | KL trapped | Hellinger trapped | L2 trapped | "
                "far minima KL / H / L2 |", "|---|---|---|---|---|---|---|"]
        for r in result["trapped"]:
            out.append(f"| {r['domain']} | {r['k']:,} | {r['n']} | {r['kl']} | "
                       f"{r['hellinger']} | {r['l2']} | {r['kl_far_minima']} / "
                       f"{r['hellinger_far_minima']} / {r['l2_far_minima']} |")
    t = result["targets"]
    out += ["", "## Targets", "",
            f"* mesh query touches N <= 2 % of the vertices (median): {t['N']}",
            f"* mesh query >= 10x faster than the full field: {t['speed']}",
            f"* median raw length ratio to the mesh shortest path: {t['ratio']}",
            f"* median taut length ratio to the optimum: {t['taut']}", ""]
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vertices", type=int, default=200_000)
    ap.add_argument("--coords", type=int, default=30)
    ap.add_argument("--pairs", type=int, default=200)
    ap.add_argument("--descent-pairs", type=int, default=200)
    ap.add_argument("--domains", nargs="+", default=gallery.names())
    ap.add_argument("--quick", action="store_true", help="small meshes, few pairs")
    args = ap.parse_args(argv)
    if args.quick:
        args.vertices, args.pairs, args.descent_pairs = 20_000, 40, 20
    result = {"machine": {"cores": os.cpu_count(), "python": platform.python_version(),
                          "numpy": np.__version__},
              "vertices": args.vertices, "coords": args.coords, "domains": []}
    for name in args.domains:
        row = domain_rows(name, args.vertices, args.coords, args.pairs, args.descent_pairs)
        result["domains"].append(row)
        print(f"{name}: mesh {row['mesh']['seconds_median'] * 1e3:.2f} ms, N "
              f"{row['mesh']['N_median']:.0f}; descent {row['descent']['seconds_median'] * 1e3:.1f}"
              f" ms; field {row['field_s'] * 1e3:.2f} ms", flush=True)
    ks = (20_000, 50_000, 200_000) if not args.quick else (5_000, 20_000)
    result["stuck"] = stuck_grid(["office", "spiral"], ks, (10, 30, 60),
                                 100 if not args.quick else 20, 40 if not args.quick else 10)
    conv_k = 20_000 if not args.quick else 5_000
    result["convergence"] = convergence("nonconvex", conv_k, (5, 10, 20, 40)) + \
        convergence("disk", conv_k, (5, 10, 20, 40))
    result["trapped"] = [trapped("spiral", 20_000 if not args.quick else 5_000, 30)]
    rows = result["domains"]
    result["targets"] = {
        "N": ", ".join(f"{r['domain']} {r['mesh']['N_fraction_median']:.2%}" for r in rows),
        "speed": ", ".join(f"{r['domain']} {r['mesh']['field_over_query']:.1f}x" for r in rows),
        "ratio": ", ".join(f"{r['domain']} mesh {r['mesh']['length_ratio_median']:.3f} / "
                           f"descent {r['descent']['length_ratio_median']:.3f}" for r in rows),
        "taut": ", ".join(f"{r['domain']} mesh {r['mesh']['taut_ratio_median']:.3f} / "
                          f"descent {r['descent']['taut_ratio_median']:.3f}" for r in rows),
    }
    md = markdown(result)
    print()
    print(md)
    RESULTS.mkdir(exist_ok=True)
    suffix = "_quick" if args.quick else ""
    (RESULTS / f"paths{suffix}.json").write_text(json.dumps(result, indent=2) + "\n")
    (RESULTS / f"paths{suffix}.md").write_text(md)


if __name__ == "__main__":
    main()
