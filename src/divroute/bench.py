"""The Fig. 10 comparison: every planner on the same mesh and the same query pairs.

Used by ``divroute bench compare`` and ``benchmarks/compare.py``.  For each method: N
(distance evaluations), path length, planning time and preprocessing time; over seeded pairs
the median and 95th percentile of each, the success rate, and the length ratio to the
``optimal`` Euclidean shortest path.
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from . import gallery
from ._validate import check_int
from .errors import DivrouteError, ParameterError
from .methods import names
from .planner import build

#: The paper's methods first, then the baselines, the exact method last (Fig. 10's panels).
_DISPLAY = ("graph", "mesh", "descent", "astar", "dijkstra", "harmonic", "diffusion", "full",
            "optimal")
#: Every registered route method, in display order (methods added later come after).
METHODS = tuple(sorted(names(), key=lambda m: (_DISPLAY.index(m) if m in _DISPLAY
                                                else len(_DISPLAY), m)))


def pct(v, q):
    return float(np.percentile(np.asarray(v, dtype=float), q)) if len(v) else None


def compare_domain(name, k, n, m, pairs, methods, seed=0, full_limit=8 * 2**30,
                   peer_options=None):
    t0 = time.perf_counter()
    p = build(name, vertices=k, coords=n)
    pre = {"mesh": time.perf_counter() - t0}
    t0 = time.perf_counter()
    p.build_graph(m)
    pre["graph"] = pre["mesh"] + time.perf_counter() - t0
    pre["descent"] = pre["mesh"]
    pts = gallery.points_inside(p.domain, 2 * pairs, seed=seed)
    starts, goals = pts[0::2], pts[1::2]
    rows = {}
    opt = {}
    for method in methods:
        opts = {"memory_limit": full_limit} if method == "full" else {}
        t0 = time.perf_counter()
        try:
            p.route(starts[0], goals[0], method=method, **opts)  # builds and warms it
        except DivrouteError as exc:
            rows[method] = {"skipped": str(exc)}
            continue
        first = time.perf_counter() - t0
        res = []
        for i, (s, g) in enumerate(zip(starts, goals)):
            r = p.route(s, g, method=method, **opts)
            res.append(r)
            if method == "optimal":
                opt[i] = r.length
        rows[method] = {"results": res, "first_query_s": first}
    out = {"domain": name, "k": p.n_vertices, "n": p.n_coords, "m": m, "pairs": pairs,
           "methods": {}}
    for method, row in rows.items():
        if "skipped" in row:
            out["methods"][method] = row
            continue
        res = row["results"]
        ratio = [r.length / opt[i] for i, r in enumerate(res) if i in opt and r.reached]
        raw = [r.raw_length / opt[i] for i, r in enumerate(res) if i in opt and r.reached]
        prep = pre.get(method, pre["mesh"])
        if method == "diffusion":
            prep += res[0].info.get("preprocessing_seconds", 0.0)
        elif method in ("full", "optimal", "harmonic"):
            prep += row["first_query_s"] - np.median([r.seconds for r in res])
        out["methods"][method] = {
            "success": float(np.mean([r.reached for r in res])),
            "N_median": pct([r.evaluated for r in res], 50),
            "N_p95": pct([r.evaluated for r in res], 95),
            "length_median": pct([r.length for r in res], 50),
            "length_p95": pct([r.length for r in res], 95),
            "seconds_median": pct([r.seconds for r in res], 50),
            "seconds_p95": pct([r.seconds for r in res], 95),
            "ratio_to_optimal_median": pct(ratio, 50),
            "ratio_to_optimal_p95": pct(ratio, 95),
            "raw_ratio_to_optimal_median": pct(raw, 50),
            "raw_ratio_to_optimal_p95": pct(raw, 95),
            "preprocessing_s": float(prep),
        }
    out["peers"] = peer_rows(p.domain, starts, goals, opt, **(peer_options or {}))
    return out


def peer_rows(domain, starts, goals, opt, *, pairs: int = 20, budget: float = 1.0) -> dict:
    """OMPL's RRT* and PRM on the first pairs: time to the first solution, and the length
    after a fixed budget; skipped, with the reason, where the optional wheel is missing."""
    from .baselines import peers

    if not peers.available():
        return {"skipped": "OMPL is not installed (pip install 'divroute[peers]')"}
    rows = {}
    for planner in peers.PLANNERS:
        res = [peers.plan(domain, s, g, planner=planner, budget=budget, seed=i)
               for i, (s, g) in enumerate(zip(starts[:pairs], goals[:pairs]))]
        first = [r.info["first_solution_seconds"] for r in res]
        ratio = [r.length / opt[i] for i, r in enumerate(res) if r.reached and i in opt]
        rows[planner] = {"pairs": len(res), "budget_s": budget,
                         "success": float(np.mean([r.reached for r in res])),
                         "first_solution_found": float(np.mean(np.isfinite(first))),
                         "first_solution_s_median": pct([f for f in first if np.isfinite(f)],
                                                        50),
                         "ratio_to_optimal_median": pct(ratio, 50),
                         "ratio_to_optimal_p95": pct(ratio, 95),
                         "cuts_a_wall": int(sum(r.info["cuts_a_wall"] for r in res))}
    return rows


def comparison_figure(planner, start, goal, methods, path):
    """Fig. 10: one panel per method, its taut path in black, its own (raw) path dashed
    grey, and the vertices it evaluated in blue (sites for the routing graph), with N, the
    taut (raw) length and the time in the title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plotting import (
        SOURCE_COLOR,
        TARGET_COLOR,
        plot_domain,
        plot_path,
        plot_points,
        save_figure,
    )

    cols = 3
    rows = (len(methods) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 3.4 * rows))
    for ax, method in zip(np.ravel(axes), methods):
        try:
            planner.route(start, goal, method=method)  # build and warm the method, untimed
            r = planner.route(start, goal, method=method)
        except DivrouteError as exc:
            ax.set_axis_off()
            ax.set_title(f"{method}: skipped", fontsize=9)
            del exc
            continue
        plot_domain(planner.domain, ax, linewidth=0.6)
        ev = planner.evaluated_vertices(method, r)
        where = planner.graph.points if method == "graph" else planner.mesh.vertices
        ev_pts = None if ev is None else where[ev]
        if ev_pts is not None and len(ev_pts):
            ax.scatter(ev_pts[:, 0], ev_pts[:, 1], s=2.0 if method != "graph" else 8.0,
                       c="#4292c6", alpha=0.6, zorder=2, linewidths=0, rasterized=True)
        if r.raw_points is not r.points:  # the method's own path, dashed, beside the taut one
            plot_path(r.raw_points, ax, color="#555555", linewidth=0.9, linestyle="--")
        plot_path(r.points, ax, linewidth=1.2)
        plot_points(start, ax, color=SOURCE_COLOR, size=25, zorder=8)
        plot_points(goal, ax, color=TARGET_COLOR, size=25, zorder=8)
        raw = "" if r.raw_points is r.points else f" (raw {r.raw_length:.2f})"
        ax.set_title(f"{method}: N = {r.evaluated:,}, l = {r.length:.2f}{raw}, "
                     f"t = {r.seconds * 1e3:.2f} ms", fontsize=9)
    for ax in np.ravel(axes)[len(methods):]:
        ax.set_axis_off()
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def _ratio(row, key):
    med, p95 = row.get(f"{key}_median"), row.get(f"{key}_p95")
    return "-" if med is None else f"{med:.3f} ({p95:.3f})"


def markdown(result):
    mach = result["machine"]
    out = ["# Fig. 10: planners side by side", "",
           f"Machine: {mach['cores']} cores, Python {mach['python']}, numpy {mach['numpy']}. "
           "Same mesh, same seeded pairs for every method; medians (p95). N: distance "
           "evaluations; harmonic counts the whole potential (k) per query; optimal counts "
           "Polyanya search nodes expanded. raw: the method's own path; taut: pulled taut "
           "in its homotopy class (the default; ms / query includes it). Preprocessing "
           "includes the build (mesh, factor, coordinates) each method needs.", ""]
    for d in result["domains"]:
        out += [f"## {d['domain']} (k = {d['k']:,}, n = {d['n']}, m = {d['m']} sites, "
                f"{d['pairs']} pairs)", "",
                "| method | success | N | length | raw / optimal | taut / optimal | "
                "ms / query | preprocessing s |", "|---|---|---|---|---|---|---|---|"]
        for method, r in d["methods"].items():
            if "skipped" in r:
                out.append(f"| {method} | skipped: {r['skipped']} | | | | | | |")
                continue
            out.append(f"| {method} | {r['success']:.0%} | {r['N_median']:.0f} "
                       f"({r['N_p95']:.0f}) | {r['length_median']:.3f} | "
                       f"{_ratio(r, 'raw_ratio_to_optimal')} | {_ratio(r, 'ratio_to_optimal')} | "
                       f"{r['seconds_median'] * 1e3:.3f} ({r['seconds_p95'] * 1e3:.2f}) | "
                       f"{r['preprocessing_s']:.2f} |")
        pe = d.get("peers", {})
        if "skipped" in pe:
            out += ["", f"OMPL peer: skipped ({pe['skipped']}).", ""]
        elif pe:
            out += ["", "OMPL peer (first pairs; time to the first solution, and the length "
                    "after the fixed budget):", "",
                    "| planner | pairs | budget s | success | first solution found | "
                    "first solution s | length / optimal |", "|---|---|---|---|---|---|---|"]
            for planner, r in pe.items():
                fs = r["first_solution_s_median"]
                rt = r["ratio_to_optimal_median"]
                out.append(f"| {planner} | {r['pairs']} | {r['budget_s']} | {r['success']:.0%} | "
                           f"{r['first_solution_found']:.0%} | "
                           f"{'-' if fs is None else f'{fs:.3f}'} | "
                           f"{'-' if rt is None else f'{rt:.3f}'} |")
        m = d["methods"]
        if all(x in m and "N_median" in m[x] for x in ("mesh", "astar", "graph")):
            n_ratio = m["mesh"]["N_median"] / m["astar"]["N_median"]
            out += ["", f"* mesh-greedy N / A* N: {n_ratio:.3f}; "
                    f"time {m['mesh']['seconds_median'] / m['astar']['seconds_median']:.3f}",
                    f"* A* time / routing-graph time: "
                    f"{m['astar']['seconds_median'] / m['graph']['seconds_median']:.0f}x", ""]
    return "\n".join(out)



def run(*, vertices=200_000, coords=30, sites=400, pairs=200, domains=("office", "holes3",
        "holes5"), methods=METHODS, quick=False, out_dir=None, suffix="",
        figure=True) -> dict:
    """Run the comparison, print nothing, return the result; with ``out_dir`` write
    ``compare{suffix}.json`` and ``.md`` there (atomically)."""
    from .modelfile import atomic_write

    check_int(pairs, "pairs", minimum=1)
    if out_dir is not None and Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise ParameterError(f"cannot write to {out_dir}: it is a file, not a folder")
    peer_options = {"pairs": 20, "budget": 1.0}
    if quick:
        vertices, pairs, sites, domains = 5_000, 20, 100, ("office",)
        peer_options = {"pairs": 3, "budget": 0.2}
    result = {"machine": {"cores": os.cpu_count(), "python": platform.python_version(),
                          "numpy": np.__version__}, "domains": []}
    for name in domains:
        result["domains"].append(compare_domain(name, vertices, coords, sites, pairs, methods,
                                                peer_options=peer_options))
    result["markdown"] = markdown(result)
    if out_dir is not None and figure:
        p = build(domains[0], vertices=vertices, coords=coords, sites=sites)
        a, b = gallery.points_inside(p.domain, 2, seed=11)
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        comparison_figure(p, a, b, [mm for mm in methods if mm != "full" or quick],
                          Path(out_dir) / f"compare{suffix}.png")
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write(out / f"compare{suffix}.json",
                     lambda fh: fh.write((json.dumps(result, indent=2) + "\n").encode()))
        atomic_write(out / f"compare{suffix}.md", lambda fh: fh.write(result["markdown"].encode()))
    return result
