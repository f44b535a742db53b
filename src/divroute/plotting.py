"""Matplotlib figures of domains, meshes, distance fields and partition points (lazy import).

Every function takes ``ax=None`` (a new equal-aspect axis is made), forwards ``**kwargs`` to
the main matplotlib call and returns the artist it drew.  Colours follow the paper: sources
green, targets red, partition points blue, saddles magenta.
"""

from __future__ import annotations

import numpy as np

from ._validate import as_points, check_choice, check_int, check_real, is_integer, is_real
from .errors import ParameterError
from .modelfile import atomic_write

SOURCE_COLOR = "#1a9641"
TARGET_COLOR = "#d7191c"
PARTITION_COLOR = "#2b83ba"
SADDLE_COLOR = "magenta"


def _axis(ax):
    if ax is None:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(7, 7))
    ax.set_aspect("equal")
    ax.set_axis_off()
    return ax


def plot_domain(
    domain, ax=None, *, facecolor="#f4f4f4", edgecolor="black", linewidth=1.2, **kwargs
):
    """The domain filled, its outer ring and holes outlined."""
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path

    ax = _axis(ax)
    verts, codes = [], []
    for ring in domain.loops:
        ring = np.asarray(ring)
        verts.extend(ring.tolist() + [ring[0].tolist()])
        codes.extend([Path.MOVETO] + [Path.LINETO] * (len(ring) - 1) + [Path.CLOSEPOLY])
    patch = PathPatch(
        Path(verts, codes), facecolor=facecolor, edgecolor=edgecolor, linewidth=linewidth, **kwargs
    )
    ax.add_patch(patch)
    xmin, ymin, xmax, ymax = domain.bounds
    pad = 0.02 * max(xmax - xmin, ymax - ymin)
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    return patch


def plot_mesh(mesh, ax=None, *, color="0.6", linewidth=0.2, **kwargs):
    """The triangle mesh's edges."""
    ax = _axis(ax)
    V, F = mesh.vertices, mesh.triangles
    kwargs.setdefault("rasterized", True)  # vector output: an image, not 600k strokes
    return ax.triplot(V[:, 0], V[:, 1], F, color=color, linewidth=linewidth, **kwargs)


#: The colour scales of :func:`plot_field`.
SCALES = ("rank", "log", "linear")


def plot_field(mesh, values, ax=None, *, isolines: int = 20, cmap="viridis",
               scale: str = "rank", colorbar: bool = False, **kwargs):
    """A scalar field on the mesh, colour-coded, with isolines.

    ``values`` may hold ``+inf`` (boundary vertices for KL): those take the largest finite
    value.  ``scale="rank"`` colours by the empirical distribution of the finite values, so
    the colours and the isolines are spread evenly over the domain however skewed the field
    is (a divergence spans many orders of magnitude); ``"log"`` uses ``log10`` and ``"linear"``
    the values themselves.
    """
    check_choice(scale, "scale", SCALES)
    isolines = 0 if isolines is False else check_int(isolines, "isolines", minimum=0)
    V, F = mesh.vertices, mesh.triangles
    try:
        v = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(f"values must be one number per mesh vertex, got "
                             f"{type(values).__name__}") from None
    if v.shape != (len(V),):
        raise ParameterError(f"values must hold one number per mesh vertex ({len(V)}), got "
                             f"shape {v.shape}")
    ax = _axis(ax)
    finite = np.isfinite(v)
    top = v[finite].max() if np.any(finite) else 1.0
    v = np.where(finite, v, top)
    if scale == "rank":
        order = np.argsort(v, kind="stable")
        r = np.empty(len(v))
        r[order] = np.linspace(0.0, 1.0, len(v))
        v = r
    elif scale == "log":
        pos = v[v > 0]
        v = np.log10(np.clip(v, pos.min() if len(pos) else 1e-300, None))
    # Rasterised in vector output (SVG, PDF): the triangles as shapes made an SVG of 67 MB
    # at k = 21k; the isolines stay vector.
    kwargs.setdefault("rasterized", True)
    art = ax.tripcolor(V[:, 0], V[:, 1], F, v, shading="gouraud", cmap=cmap, **kwargs)
    if isolines:
        ax.tricontour(V[:, 0], V[:, 1], F, v, levels=isolines, colors="white",
                      linewidths=0.4, alpha=0.6)
    if colorbar:
        label = {"rank": "quantile of d", "log": "log10 d", "linear": "d"}.get(scale, scale)
        ax.figure.colorbar(art, ax=ax, shrink=0.7, label=label)
    return art


def plot_points(points, ax=None, *, color=PARTITION_COLOR, size=18, zorder=5, **kwargs):
    """Scatter points (partition points by default, in blue)."""
    P, _ = as_points(points)
    ax = _axis(ax)
    return ax.scatter(
        P[:, 0],
        P[:, 1],
        s=size,
        c=color,
        zorder=zorder,
        edgecolors="white",
        linewidths=0.5,
        **kwargs,
    )


def plot_path(points, ax=None, *, color="black", linewidth=1.6, **kwargs):
    """A path as a polyline."""
    P, _ = as_points(points)
    ax = _axis(ax)
    (line,) = ax.plot(P[:, 0], P[:, 1], color=color, linewidth=linewidth, zorder=4, **kwargs)
    return line


def plot_planner_field(planner, target, ax=None, *, sources=(), show_mesh=False,
                       show_partition=True, divergence=None, **kwargs):
    """The distance field to ``target`` over the domain, with the target (red), optional
    sources (green) and the partition points (blue)."""
    ax = _axis(ax)
    plot_domain(planner.domain, ax, facecolor="none", zorder=3)
    field = planner.distance_field(target, divergence=divergence)
    art = plot_field(planner.mesh, field, ax, **kwargs)
    if show_mesh:
        plot_mesh(planner.mesh, ax)
    if show_partition:
        plot_points(planner.partition_points, ax)
    t = planner.mesh.vertices[target] if np.ndim(target) == 0 else np.asarray(target)
    plot_points(t, ax, color=TARGET_COLOR, size=60, zorder=9)
    for s in sources:
        plot_points(s, ax, color=SOURCE_COLOR, size=40, zorder=6)
    return art


def plot_paths(planner, target, sources, ax=None, *, method="descent", divergence=None,
               show_field=True, show_saddles=True, show_mesh=False, show_raw=False,
               **kwargs):
    """Fig. 2-4: paths from several sources (green) to one target (red) over the field,
    with the partition points (blue) and the saddles of the field (magenta).  The paths are
    pulled taut (:mod:`divroute.taut`); ``show_raw`` also draws each method's own path,
    dashed.

    ``target`` is an (x, y) point or an interior mesh vertex's index; ``sources`` a list of
    (x, y) points (one point alone is one source).

    Returns the list of :class:`~divroute.path.PathResult` drawn.
    """
    if is_integer(target):
        planner.target_coordinates(target)  # an interior vertex, or the reason it is not
        target = planner.mesh.vertices[int(target)]
    if np.shape(sources) == (2,) and all(is_real(v) for v in np.ravel(sources).tolist()):
        sources = [sources]
    ax = _axis(ax)
    if show_field:
        plot_planner_field(planner, target, ax, sources=sources, show_mesh=show_mesh,
                           divergence=divergence, **kwargs)
    else:
        plot_domain(planner.domain, ax)
        plot_points(planner.partition_points, ax)
        plot_points(target, ax, color=TARGET_COLOR, size=60, zorder=7)
        for s in sources:
            plot_points(s, ax, color=SOURCE_COLOR, size=40, zorder=6)
    paths = [planner.route(s, target, method=method, divergence=divergence) for s in sources]
    for p in paths:
        if show_raw:
            plot_path(p.raw_points, ax, color="#555555", linewidth=1.0, linestyle="--")
        plot_path(p.points, ax)
    if show_saddles:
        crit = planner.critical_points(target, divergence=divergence)
        if len(crit.saddles):
            plot_points(crit.positions["saddles"], ax, color=SADDLE_COLOR, size=45, zorder=8,
                        marker="D")
    return paths


def save_figure(fig, path, *, dpi: float | str = 150) -> None:
    """Save a figure atomically (PNG, SVG or PDF by the file's suffix)."""
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    if not isinstance(fig, Figure):
        raise ParameterError(f"fig must be a matplotlib Figure, got {type(fig).__name__}")
    fmt = str(path).rsplit(".", 1)[-1].lower() if "." in str(path) else ""
    if fmt not in ("png", "svg", "pdf"):
        raise ParameterError(f"figure file must end in .png, .svg or .pdf, got {path}")
    if dpi == "figure":  # matplotlib's: the figure's own
        dpi = fig.dpi
    dpi = check_real(dpi, "dpi", what='a positive number of dots per inch or "figure"',
                     finite=True)
    w, h = fig.get_size_inches() * dpi
    if not dpi > 0 or w * h > MAX_PIXELS:
        raise ParameterError(f"dpi must be a positive number giving at most {MAX_PIXELS:,} "
                             f"pixels; dpi={dpi:g} gives {w:,.0f} x {h:,.0f} for this "
                             f"{fig.get_size_inches()[0]:g} x {fig.get_size_inches()[1]:g} "
                             "inch figure")
    atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, dpi=dpi, bbox_inches="tight"))
    plt.close(fig)


#: The largest figure :func:`save_figure` draws (a 1e6-dpi PNG ran out of memory inside
#: matplotlib): 400 megapixels, 1.6 GB as RGBA.
MAX_PIXELS = 400_000_000

DELAUNAY_COLOR = "black"
AUGMENTED_COLOR = "#d7191c"
CELL_COLOR = "#a6cee3"


def plot_graph(graph, ax=None, *, linewidth=0.6, site_size=6, **kwargs):
    """The routing graph (or a routing table): its initial edges (geodesic Voronoi or
    Delaunay) black, augmented edges red (geodesic ones along their polylines), sites as
    dots.  Returns the two LineCollections."""
    from matplotlib.collections import LineCollection

    if not all(hasattr(graph, a) for a in ("points", "polylines", "augmented")):
        raise ParameterError(f"graph must be a routing graph (planner.graph, built by "
                             f"planner.build_graph) or a routing table, got "
                             f"{type(graph).__name__}")
    ax = _axis(ax)
    base = [p for p, a in zip(graph.polylines, graph.augmented) if not a]
    aug = [p for p, a in zip(graph.polylines, graph.augmented) if a]
    lc1 = LineCollection(base, colors=DELAUNAY_COLOR, linewidths=linewidth, zorder=4, **kwargs)
    lc2 = LineCollection(aug, colors=AUGMENTED_COLOR, linewidths=linewidth * 1.5, zorder=5)
    ax.add_collection(lc1)
    ax.add_collection(lc2)
    ax.scatter(graph.points[:, 0], graph.points[:, 1], s=site_size, c="black", zorder=6)
    return lc1, lc2


def local_voronoi_cell(planner, site: int, *, chunk: int = 50_000):
    """Mesh vertices z of the local Voronoi cell of a site (Definition 3):
    ``d_f(z, s) < d_f(z, r)`` for every neighbour r of s (z is the first argument)."""
    from .divergence import distance_matrix

    g = planner.require_graph()
    if not is_integer(site) or not 0 <= site < g.m:
        raise ParameterError(f"site must be a site index 0..{g.m - 1}, got {site!r}")
    cols = np.r_[site, g.neighbours(site)]
    Z = g.coords[cols].astype(np.float64)
    Phi = np.maximum(planner.coordinates, np.finfo(np.float32).tiny)
    inside = np.zeros(planner.n_vertices, dtype=bool)
    for a in range(0, planner.n_vertices, chunk):
        D = distance_matrix(g.divergence, Phi[a:a + chunk], Z)
        inside[a:a + chunk] = np.all(D[:, :1] < D[:, 1:], axis=1)
    return inside


def plot_local_voronoi(planner, site: int, ax=None, *, color=CELL_COLOR, **kwargs):
    """A site's local Voronoi cell in light blue (Fig. 5), with the site in red."""
    from matplotlib.colors import ListedColormap

    ax = _axis(ax)
    inside = local_voronoi_cell(planner, site).astype(float)
    V, F = planner.mesh.vertices, planner.mesh.triangles
    kwargs.setdefault("rasterized", True)
    art = ax.tripcolor(V[:, 0], V[:, 1], F, inside, cmap=ListedColormap(["none", color]),
                       vmin=0, vmax=1, shading="flat", zorder=2, **kwargs)
    plot_points(planner.graph.points[site], ax, color=TARGET_COLOR, size=50, zorder=8)
    return art


def plot_routing_tree(planner, target, ax=None, *, divergence=None, field=True, linewidth=2.0):
    """Fig. 9: the routing tree of a target site (every site's greedy next hop, thick black)
    over the colour-coded field of that site."""
    from matplotlib.collections import LineCollection

    ax = _axis(ax)
    g = planner.graph
    t = planner._nearest_site(target)
    if field:
        plot_planner_field(planner, g.points[t], ax, show_partition=False,
                           divergence=divergence)
    else:
        plot_domain(planner.domain, ax)
    nxt = planner.routing_tree(t)
    segs = [g.edge_polyline(int(s), int(r)) for s, r in enumerate(nxt) if r >= 0]
    lc = LineCollection(segs, colors="black", linewidths=linewidth, zorder=5)
    ax.add_collection(lc)
    plot_points(g.points[t], ax, color=TARGET_COLOR, size=70, zorder=8)
    return lc
