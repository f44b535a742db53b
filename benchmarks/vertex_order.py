"""Vertex order and route latency: the Hilbert-curve numbering of the mesh against the
reverse Cuthill-McKee numbering it replaced, side by side in one run.

For each domain (the office, a depot ROS map of our own making, and a 256^2 grid with 20 %
random blocked cells from the cluttered benchmark), two planners are built at k vertices
with a routing graph of m sites, identical but for the vertex numbering (the RCM one by
swapping :func:`divroute.mesh._locality_order` for the old function during its build).  On
the same seeded pairs, alternating the two planners route by route: the ``seconds`` of
``mesh``, ``descent`` and ``graph`` routes (taut, the default), medians, *warm* (routes
back to back) and *cold* (a 64 MiB array summed before every route, which evicts the
caches as the work between a service's requests does).  Also: the median index gap
|i - j| over the mesh edges, and whether both orders give paths of the same length.

Prints markdown and writes ``results/vertex_order.{md,json}``.

Usage::

    python benchmarks/vertex_order.py [--vertices 200000] [--pairs 200]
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

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE))

import _maps  # noqa: E402
from cluttered import make_domain  # noqa: E402

import divroute  # noqa: E402
from divroute import gallery  # noqa: E402
from divroute import mesh as mesh_module  # noqa: E402
from divroute.maps import resolve_domain  # noqa: E402
from divroute.topology import vertex_graph  # noqa: E402

RESULTS = HERE / "results"
METHODS = ("mesh", "descent", "graph")
FLUSH = np.ones(64 * 2**20 // 8)


def rcm_order(V, F):
    """The numbering before: reverse Cuthill-McKee on the vertex graph."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    k = len(V)
    indptr, indices = vertex_graph(k, F)
    A = sp.csr_matrix((np.ones(len(indices), dtype=np.int8), indices, indptr), shape=(k, k))
    return np.asarray(reverse_cuthill_mckee(A, symmetric_mode=True), dtype=np.int64)


def build_rcm(domain, **kw):
    """``divroute.build`` with the RCM numbering.  The mesher calls ``_locality_order(V)``
    just after orienting the triangles ``F`` (Triangle's numbering); RCM needs F, read from
    the calling frame."""
    import inspect

    saved = mesh_module._locality_order

    def rcm(V):
        return rcm_order(V, inspect.currentframe().f_back.f_locals["F"])

    mesh_module._locality_order = rcm
    try:
        return divroute.build(domain, **kw)
    finally:
        mesh_module._locality_order = saved


def gap(planner):
    top = planner.mesh.topology
    src = np.repeat(np.arange(planner.n_vertices), np.diff(top.indptr))
    return float(np.median(np.abs(top.indices - src)))


def domain_row(name, k, m, pairs, folder):
    if name == "random20-256":
        dom, _ = make_domain(name)
    else:
        src = _maps.make(name, folder)
        dom = resolve_domain(src)
    kw = {"vertices": k, "sites": m}
    planners = {"hilbert": divroute.build(dom, **kw), "rcm": build_rcm(dom, **kw)}
    pts = gallery.points_inside(dom, 2 * pairs, seed=4)
    S, G = pts[0::2], pts[1::2]
    row = {"domain": name, "k": {o: p.n_vertices for o, p in planners.items()},
           "index_gap_median": {o: gap(p) for o, p in planners.items()}, "methods": {}}
    for method in METHODS:
        for p in planners.values():
            p.route(S[0], G[0], method=method)  # compiled and prepared, not timed
        times = {(o, c): [] for o in planners for c in ("warm", "cold")}
        lengths = {o: [] for o in planners}
        for cold in (False, True):
            for i, (s, g) in enumerate(zip(S, G)):
                order = list(planners) if i % 2 == 0 else list(planners)[::-1]
                for o in order:
                    if cold:
                        FLUSH.sum()
                    r = planners[o].route(s, g, method=method)
                    times[(o, "cold" if cold else "warm")].append(r.seconds)
                    if not cold:
                        lengths[o].append(r.length)
        same = float(np.mean(np.isclose(lengths["hilbert"], lengths["rcm"], rtol=1e-9)))
        row["methods"][method] = {
            f"{o}_{c}_median_us": 1e6 * statistics.median(v) for (o, c), v in times.items()}
        row["methods"][method]["same_length_fraction"] = same
        print(name, method, {k: round(v, 1) for k, v in row["methods"][method].items()},
              flush=True)
    return row


def markdown(rows, meta) -> str:
    out = ["# Vertex order and route latency", "",
           f"Machine: {meta['machine']}. k = {meta['vertices']:,} target vertices, "
           f"m = {meta['sites']} sites, {meta['pairs']} seeded pairs; route `seconds`, "
           "medians, taut paths. Hilbert (now) and RCM (before) planners alternate route by "
           "route in one run. warm: routes back to back; cold: a 64 MiB array summed before "
           "every route. Same length: fraction of pairs whose two paths have equal length "
           "(1e-9): the numbering only reorders ties.", "",
           "| domain | method | index gap Hilbert / RCM | warm Hilbert | warm RCM | ratio | "
           "cold Hilbert | cold RCM | ratio | same length |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        g = r["index_gap_median"]
        for method, t in r["methods"].items():
            out.append(
                f"| {r['domain']} | {method} | {g['hilbert']:.0f} / {g['rcm']:.0f} | "
                f"{t['hilbert_warm_median_us']:.0f} us | {t['rcm_warm_median_us']:.0f} us | "
                f"{t['hilbert_warm_median_us'] / t['rcm_warm_median_us']:.2f} | "
                f"{t['hilbert_cold_median_us']:.0f} us | {t['rcm_cold_median_us']:.0f} us | "
                f"{t['hilbert_cold_median_us'] / t['rcm_cold_median_us']:.2f} | "
                f"{100 * t['same_length_fraction']:.0f} % |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vertices", type=int, default=200_000)
    ap.add_argument("--sites", type=int, default=400)
    ap.add_argument("--pairs", type=int, default=200)
    ap.add_argument("--domains", nargs="*", default=["office", "depot", "random20-256"])
    args = ap.parse_args(argv)
    meta = {"machine": f"{os.cpu_count()} cores, Python {platform.python_version()}, "
                       f"numpy {np.__version__}",
            "vertices": args.vertices, "sites": args.sites, "pairs": args.pairs,
            "date": time.strftime("%Y-%m-%d")}
    with tempfile.TemporaryDirectory() as folder:
        rows = [domain_row(d, args.vertices, args.sites, args.pairs, Path(folder))
                for d in args.domains]
    text = markdown(rows, meta)
    print(text)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "vertex_order.md").write_text(text)
    (RESULTS / "vertex_order.json").write_text(json.dumps({"meta": meta, "rows": rows},
                                                          indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
