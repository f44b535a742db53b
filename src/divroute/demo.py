"""The demo: build a gallery domain, route with the paper's three methods, check the routing
graph, and write the figures, the model and a short report (``divroute demo``)."""

from __future__ import annotations

import os
from pathlib import Path

from . import gallery
from .errors import ParameterError
from .modelfile import atomic_write
from .planner import build


def run_demo(domain=None, out="divroute-demo", *, vertices=200_000, coords=None, sites=400,
             progress=False):
    """Build ``domain`` (a gallery name, default the office), route from 6 seeded sources to
    one target by descent, the mesh walk and the routing graph, check property (7) over
    every pair of sites, and write ``field.png``, ``paths.png``, ``graph.png``, ``tree.png``,
    ``model.npz`` and ``report.md`` into the folder ``out`` (created after the build, so a
    refused build leaves nothing).

    Returns
    -------
    planner, the files written, the paths (descent, mesh, graph per source), the check
    """
    name = domain or gallery.DEFAULT
    if name not in gallery.names():
        raise ParameterError(f"--domain must be a gallery domain ({', '.join(gallery.names())})"
                             f", got {name!r}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"cannot write to {out}: it is a file, not a folder")
    planner = build(name, vertices=vertices, coords=coords, sites=sites, progress=progress)
    out.mkdir(parents=True, exist_ok=True)
    # The set is written into a folder of its own inside ``out`` and moved into place at
    # the end, file by file (renames): an interrupted run leaves the previous set whole,
    # not a mix of two runs (a QA sweep: a new field.png beside the old report).
    import shutil
    import tempfile

    stage = Path(tempfile.mkdtemp(prefix=".divroute-demo-", dir=out))
    try:
        names, paths, check = _write_set(planner, name, stage)
        for filename in names:
            os.replace(stage / filename, out / filename)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return planner, [out / f for f in names], paths, check


def _write_set(planner, name, out):
    """The demo's figures, model and report into the folder ``out``: (their names, the
    paths, the check)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plotting import (
        plot_domain,
        plot_graph,
        plot_paths,
        plot_planner_field,
        plot_routing_tree,
        save_figure,
    )

    pts = gallery.points_inside(planner.domain, 7, seed=1)
    target, sources = pts[0], pts[1:]
    for method in ("mesh", "descent", "graph"):  # load the compiled kernels, untimed
        planner.route(sources[0], target, method=method)
    figures = []

    def figure(filename, title, draw):
        fig, ax = plt.subplots(figsize=(9, 6))
        result = draw(ax)
        ax.set_title(title)
        save_figure(fig, out / filename)
        figures.append(out / filename)
        return result

    figure("field.png", f"{name}: KL distance to the red target (n = {planner.n_coords}, "
           f"k = {planner.n_vertices:,})", lambda ax: plot_planner_field(planner, target, ax))
    paths = figure("paths.png", "gradient-descent paths (dashed), pulled taut (black), from "
                   "the green sources; saddles in magenta",
                   lambda ax: plot_paths(planner, target, sources, ax, method="descent",
                                         show_raw=True))
    st = planner.graph.stats
    figure("graph.png", f"greedy routing graph: {st['m']} sites, geodesic Voronoi edges black, "
           f"{st['augmented_edges']} augmented edges red",
           lambda ax: (plot_domain(planner.domain, ax), plot_graph(planner.graph, ax)))
    figure("tree.png", "routing tree of the red site over its KL field",
           lambda ax: plot_routing_tree(planner, target, ax))
    mesh_paths = [planner.route(s, target, method="mesh") for s in sources]
    graph_paths = [planner.route(s, target, method="graph") for s in sources]
    check = planner.check_greedy()
    planner.save(out / "model.npz")
    lines = [f"# divroute demo: {name}", "", f"`{planner!r}`", "",
             "| source | method | length | hops | evaluated | stuck | ms |",
             "|---|---|---|---|---|---|---|"]
    for s, pd, pm, pg in zip(sources, paths, mesh_paths, graph_paths):
        for p in (pd, pm, pg):
            lines.append(f"| ({s[0]:.2f}, {s[1]:.2f}) | {p.method} | {p.length:.3f} | "
                         f"{p.hops} | {p.evaluated} | {p.stuck} | {p.seconds * 1e3:.2f} |")
    lines += ["", f"Routing graph: {st['m']} sites, {st['delaunay_edges']} Delaunay and "
              f"{st['augmented_edges']} augmented edges; greedy check over "
              f"{check['pairs_checked']:,} ordered pairs: {len(check['violations'])} "
              f"violations, {len(check['routing_failures'])} routing failures.", "",
              "![field](field.png)", "", "![paths](paths.png)", "", "![graph](graph.png)", "",
              "![tree](tree.png)", ""]
    report = out / "report.md"
    atomic_write(report, lambda fh: fh.write("\n".join(lines).encode()))
    names = [f.name for f in figures] + ["report.md", "model.npz"]
    return names, list(paths) + mesh_paths + graph_paths, check
