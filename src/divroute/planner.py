"""The Planner facade: build a model from a domain, query distances, save and load it."""

from __future__ import annotations

import os
import time
from functools import cached_property
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import __version__
from .coordinates import COORD_FLOOR, FULL_KERNEL_LIMIT, HarmonicSolver
from .divergence import FieldEvaluator, get_divergence, naive_distance
from .domain import _WKT_TYPES, Domain, as_domain
from .errors import DivrouteError, ModelFileError, OutsideDomainError, ParameterError
from .laplacian import negative_cotangent_weights
from .mesh import (
    GUARD_FRACTION,
    MAX_VERTICES,
    MIN_VERTICES,
    BoundaryLoops,
    Mesh,
    mesh_spacing,
    simplified_loops,
    triangulate,
)
from .modelfile import load_npz, pack_list, require, save_npz, unpack_list
from .partition import BASES, RULES, Partition, basis_values, make_partition
from .progress import as_progress

MODEL_KIND = "model"
MODEL_VERSION = 1
MIN_COORDS = 3


def _resolve_domain(domain) -> Domain:
    """A Domain from a Domain, a gallery name, a file path, or anything :func:`as_domain` takes."""
    if isinstance(domain, (str, Path)) and not str(domain).lstrip().upper().startswith(
            (*_WKT_TYPES, "{", "[")):
        from . import gallery
        from .maps import SUFFIXES, read_domain

        if isinstance(domain, str) and domain in gallery.names():
            return gallery.get(domain)
        # A missing file with a map suffix is a missing file (ModelFileError, from the reader).
        if not Path(domain).exists() and Path(domain).suffix.lower() not in SUFFIXES:
            raise ParameterError(
                f"domain {str(domain)!r} is neither a gallery domain "
                f"({', '.join(gallery.names())}) nor an existing file")
        if Path(domain).suffix.lower() in SUFFIXES:
            return read_domain(domain)  # multi-part polygons: the largest part, as in the CLI
    return as_domain(domain)


def _check_path(path) -> None:
    if not isinstance(path, (str, os.PathLike)):
        raise ParameterError(f"expected a file path, got {type(path).__name__}")


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed must be an integer >= 0, got {seed!r}")
    return int(seed)


#: The keyword options of :meth:`Planner.route`, per method.
_ROUTE_OPTIONS = {"descent": ("max_steps",), "harmonic": ("variant", "log_space"),
                  "full": ("memory_limit",)}


def _check_route_options(method: str, options: dict) -> None:
    unknown = sorted(set(options) - set(_ROUTE_OPTIONS.get(method, ())))
    if unknown:  # an option the method would ignore (or choke on) is a mistake
        takes = ", ".join(_ROUTE_OPTIONS.get(method, ())) or "no options"
        raise ParameterError(f"method {method!r} takes {takes}, got "
                             f"{', '.join(map(repr, unknown))}")
    steps = options.get("max_steps")
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, (int, np.integer))
                              or steps < 1):
        raise ParameterError(f"max_steps must be None or an integer >= 1, got {steps!r}")
    if not isinstance(options.get("log_space", True), (bool, np.bool_)):
        raise ParameterError(f"log_space must be a bool, got {options['log_space']!r}")
    limit = options.get("memory_limit")
    if limit is not None and (isinstance(limit, bool) or
                              not isinstance(limit, (int, float, np.integer, np.floating))):
        raise ParameterError(f"memory_limit must be None or a number of bytes, got {limit!r}")


#: Coordinates used when ``build`` is given none, and the margin over the loop count.
DEFAULT_COORDS = 30
EXTRA_COORDS = 20


def default_coords(domain: Domain) -> int:
    """The default number of reduced coordinates for ``domain``.

    Rule: ``max(30, loops + 20)`` where loops = 1 + holes.  Every boundary loop needs a
    segment of its own (partition rule "uniform" gives each loop at least one), so a map with
    dozens of obstacles gets one coordinate per obstacle plus 20 that the loops share in
    proportion to their lengths; a domain with up to 10 holes gets the paper's 30.
    """
    return max(DEFAULT_COORDS, len(domain.loops) + EXTRA_COORDS)


def build(
    domain,
    *,
    vertices: int = 200_000,
    coords: int | None = None,
    partition: str = "uniform",
    basis: str = "box",
    width: float | None = None,
    divergence="kl",
    seed: int = 0,
    max_segment_length: float | None = None,
    min_angle: float = 25.0,
    backend: str = "auto",
    sites=None,
    site_method: str = "fps",
    progress=False,
) -> Planner:
    """Build a planner: mesh, factor, solve the reduced coordinates.

    Parameters
    ----------
    domain : Domain, gallery name, shapely geometry, GeoJSON dict, WKT string or file path
    vertices : int
        Target number of mesh vertices k (reached within 15 %).
    coords : int, optional
        Number n of reduced coordinates (>= 3, Theorem 1); with ``partition="edges"`` a lower
        bound (one segment per polygon edge at least).  Default (None): see
        :func:`default_coords` -- 30, grown to cover every boundary loop on maps with many
        obstacles.
    partition : {"uniform", "edges"}
        Boundary partition rule, see :mod:`divroute.partition`.
    basis : {"box", "tent", "gaussian"}
    width : float, optional
        Basis width in segment lengths (:func:`divroute.partition.basis_values`).
    divergence : str or callable
        ``"kl"``, ``"rkl"``, ``"hellinger"``, ``"chi2"``, ``"l2"`` or a strictly convex f with
        f(1) = 0.  Only the default for queries; every query can name another.
    seed : int
        Seed of every random choice made later (site sampling); the build itself is
        deterministic.
    backend : str
        Sparse Cholesky backend, ``"auto"`` for the fastest available.
    sites : int or (m, 2) array, optional
        Also build the greedy routing graph (:meth:`Planner.build_graph`) on this many sites
        (chosen by ``site_method``: ``"fps"`` even coverage, ``"random"`` seeded), or on
        these points.
    progress : bool
        Progress bars on stderr.

    Returns
    -------
    Planner

    Examples
    --------
    >>> import divroute
    >>> p = divroute.build("disk", vertices=2000, coords=8)
    >>> p.coordinates.shape[1]
    8
    >>> bool(abs(p.coordinates.sum(axis=1) - 1).max() < 1e-9)
    True
    """
    prog = as_progress(progress)
    dom = _resolve_domain(domain)
    if coords is None:
        coords = default_coords(dom)
    if isinstance(coords, bool) or not isinstance(coords, (int, np.integer)):
        raise ParameterError(f"coords must be an integer, got {coords!r}")
    if coords < MIN_COORDS:
        raise ParameterError(
            f"coords must be at least {MIN_COORDS} (Theorem 1 needs n >= 3), got {coords}"
        )
    if partition not in RULES:
        raise ParameterError(f"partition must be one of {', '.join(RULES)}, got {partition!r}")
    if basis not in BASES:
        raise ParameterError(f"basis must be one of {', '.join(BASES)}, got {basis!r}")
    if isinstance(vertices, bool) or not isinstance(vertices, (int, np.integer)):
        raise ParameterError(f"vertices must be an integer, got {vertices!r}")
    if not MIN_VERTICES <= vertices <= MAX_VERTICES:
        raise ParameterError(f"vertices must be between {MIN_VERTICES} and {MAX_VERTICES:,}, "
                             f"got {vertices:,}")
    _check_seed(seed)
    div = get_divergence(divergence)
    t_start = time.perf_counter()
    spacing = mesh_spacing(dom.area, int(vertices))
    loops = simplified_loops(dom, spacing)
    part = make_partition(loops, int(coords), partition, max_segment_length=max_segment_length)
    if part.n >= 0.5 * vertices:
        raise ParameterError(
            f"{part.n} coordinates need a mesh far larger than vertices={vertices}"
        )
    guard = GUARD_FRACTION * spacing if basis == "box" else 0.0
    with prog.step(f"meshing (~{int(vertices):,} vertices)"):
        mesh = triangulate(
            dom,
            int(vertices),
            min_angle=min_angle,
            loops=loops,
            marks=part.marks(len(loops.loops), guard=guard),
            spacing=spacing,
            progress=prog.message,
        )
    with prog.step("factorising the Laplacian"):
        solver = HarmonicSolver(mesh, backend=backend)
    neg_edges, _ = negative_cotangent_weights(mesh.vertices, mesh.triangles)
    mesh.info["negative_cotangent_weights"] = int(len(neg_edges))
    if len(neg_edges):
        prog.message(f"note: {len(neg_edges)} mesh edges have negative cotangent weights")
    G = basis_values(part, mesh.loop_vertices, mesh.loop_arclength, basis, width)
    block = 16  # the CHOLMOD solves measured fastest in blocks of 8-16 columns
    with prog.loop("solving for coordinates", part.n, unit="coord") as advance:
        Phi = solver.extend(G, block=block, progress=advance)
    timings = {
        "mesh": prog.timings.get(f"meshing (~{int(vertices):,} vertices)"),
        "factor": solver.factor_seconds,
        "solve": solver.solve_seconds,
        "total": time.perf_counter() - t_start,
    }
    params = {
        "vertices": int(vertices),
        "coords": int(coords),
        "partition": partition,
        "basis": basis,
        "width": width,
        "divergence": div.name if div.transform is not None else "custom",
        "seed": int(seed),
        "max_segment_length": max_segment_length,
        "min_angle": min_angle,
        "backend": solver.backend,
    }
    planner = Planner(dom, mesh, part, Phi, params=params, timings=timings)
    planner._divergence = div
    if sites is not None:
        with prog.step("routing graph"):
            planner.build_graph(sites, method=site_method, seed=seed)
    return planner


class Planner:
    """A built model: domain, mesh, partition and the reduced coordinates of every vertex.

    Build one with :func:`build` or :func:`load`.  Attributes: ``domain``, ``mesh``,
    ``partition``, ``coordinates`` (k, n) float64, ``partition_points`` (n, 2), ``params``,
    ``timings``.
    """

    def __init__(
        self,
        domain: Domain,
        mesh: Mesh,
        partition: Partition,
        coordinates: NDArray[np.float64],
        *,
        params: dict,
        timings: dict | None = None,
    ):
        self.domain = domain
        self.mesh = mesh
        self.partition = partition
        self.coordinates = coordinates
        self.params = dict(params)
        self.timings = dict(timings or {})
        self._fields: dict[str, FieldEvaluator] = {}
        self._divergence = (
            get_divergence(self.params.get("divergence", "kl"))
            if self.params.get("divergence", "kl") != "custom"
            else get_divergence("kl")
        )

    # -- basic facts --------------------------------------------------------------------
    @property
    def n_vertices(self) -> int:
        return self.mesh.n_vertices

    @property
    def n_coords(self) -> int:
        return self.coordinates.shape[1]

    @property
    def partition_points(self) -> NDArray[np.float64]:
        return self.partition.points

    @property
    def divergence(self):
        return self._divergence

    @property
    def memory_bytes(self) -> int:
        """Bytes held by the coordinates, the stored field transforms and the mesh."""
        total = self.coordinates.nbytes + self.mesh.vertices.nbytes + self.mesh.triangles.nbytes
        total += sum(f.nbytes for f in self._fields.values())
        return int(total)

    def __repr__(self) -> str:
        name = self.domain.name or "domain"
        return (
            f"<Planner {name}: k={self.n_vertices:,} vertices, n={self.n_coords} coords, "
            f"{len(self.mesh.boundary):,} boundary vertices, {self.params.get('basis')} "
            f"basis, {self._divergence.name}, {self.memory_bytes / 2**20:.1f} MiB>"
        )

    # -- queries -----------------------------------------------------------------------
    def field_evaluator(self, divergence=None) -> FieldEvaluator:
        """The (cached) fast one-to-all evaluator for a divergence."""
        div = self._divergence if divergence is None else get_divergence(divergence)
        key = div.name if div.transform else f"custom-{id(div)}"
        if key not in self._fields:
            self._fields[key] = FieldEvaluator(
                self.coordinates, div, segment_lengths=self.partition.segment_lengths
            )
        return self._fields[key]

    def coordinates_at(self, points: ArrayLike) -> NDArray[np.float64]:
        """Reduced coordinates at arbitrary points (barycentric interpolation), (N, n).

        A single point ``(x, y)`` gives an (n,) vector.  Points outside the mesh raise
        :class:`OutsideDomainError`.
        """
        try:
            P = np.asarray(points, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"points must be an (N, 2) array of numbers ({exc})") from None
        single = P.ndim == 1
        tri, W = self.mesh.locate(P)
        out = np.einsum("ij,ijk->ik", W, self.coordinates[self.mesh.triangles[tri]])
        np.maximum(out, 0.0, out=out)
        return out[0] if single else out

    def target_coordinates(self, target) -> NDArray[np.float64]:
        """Coordinates of a target given as a vertex index or an (x, y) point."""
        if isinstance(target, (int, np.integer)) and not isinstance(target, bool):
            i = int(target)
            if not 0 <= i < self.n_vertices:
                raise ParameterError(f"vertex index {i} is out of range 0..{self.n_vertices - 1}")
            return self.coordinates[i]
        try:
            P = np.asarray(target, dtype=np.float64)
        except (TypeError, ValueError):
            raise ParameterError(
                f"a target is a vertex index or an (x, y) point, got {target!r:.60}"
            ) from None
        if P.shape != (2,):
            raise ParameterError(
                f"a target is a vertex index or an (x, y) point, got shape {P.shape}"
            )
        self.check_inside(P)
        y = self.coordinates_at(P)
        return np.maximum(y, COORD_FLOOR)

    def check_inside(self, point: ArrayLike, *, what="point") -> None:
        """Raise OutsideDomainError unless the points are strictly inside the domain.

        ``what`` names the point in the message (a string, or one name per point).
        """
        try:
            P = np.asarray(point, dtype=np.float64).reshape(-1, 2)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"expected (x, y) points, got {point!r} ({exc})") from None
        finite = np.isfinite(P).all(axis=1)
        if not finite.all():
            i = int(np.flatnonzero(~finite)[0])
            name = what if isinstance(what, str) else what[i]
            raise OutsideDomainError(f"{name} ({P[i, 0]}, {P[i, 1]}) is not a finite point")
        inside = self.domain.contains(P)
        if not np.all(inside):
            i = int(np.flatnonzero(~inside)[0])
            x, y = P[i]
            name = what if isinstance(what, str) else what[i]
            where = (
                "on the boundary of"
                if self.domain.boundary_distance(np.array([[x, y]]))[0]
                <= 1e-12 * self.domain.diameter
                else "outside"
            )
            raise OutsideDomainError(
                f"{name} ({x:.6g}, {y:.6g}) is {where} the domain (or in a hole)"
            )

    def distance_field(
        self, target, *, divergence=None, exact: bool = False
    ) -> NDArray[np.float64]:
        """``d_f(target, x_i)`` for every mesh vertex i, (k,) float64.

        Parameters
        ----------
        target : int vertex index or (x, y) point
        divergence : optional override of the planner's divergence
        exact : bool
            Use the double-precision elementwise formula instead of the float32 product.
        """
        y = self.target_coordinates(target)
        div = self._divergence if divergence is None else get_divergence(divergence)
        if exact:
            return naive_distance(div, y, self.coordinates, self.partition.segment_lengths)
        return self.field_evaluator(div).field(y)

    def distance(self, target, points, *, divergence=None) -> NDArray[np.float64]:
        """Exact (float64) ``d_f(target, z)`` for a few points z (vertex indices or (N, 2))."""
        y = self.target_coordinates(target)
        div = self._divergence if divergence is None else get_divergence(divergence)
        pts = np.asarray(points)
        if pts.dtype.kind in "iu" and pts.size and (pts.min() < 0 or pts.max() >= self.n_vertices):
            bad = int(pts.min() if pts.min() < 0 else pts.max())
            raise ParameterError(f"vertex index {bad} is out of range 0..{self.n_vertices - 1}")
        Z = self.coordinates[pts] if pts.dtype.kind in "iu" else self.coordinates_at(pts)
        return naive_distance(div, y, np.atleast_2d(Z), self.partition.segment_lengths)

    # -- paths -------------------------------------------------------------------------
    @cached_property
    def _prepared_domain(self):
        """The domain grown by 1e-9 of its diameter (rounding on the boundary is inside)."""
        import shapely

        # Buffered at the origin and by at least a few ulps of the coordinates: far from the
        # origin (offset 1e12, extent 10) GEOS returned an empty polygon for 1e-9 x diameter.
        lo = np.asarray(self.domain.bounds[:2])
        grow = max(1e-9 * self.domain.diameter,
                   8 * np.finfo(np.float64).eps * float(np.abs(self.domain.bounds).max()))
        poly = shapely.transform(shapely.transform(self.domain.to_shapely(), lambda c: c - lo)
                                 .buffer(grow), lambda c: c + lo)
        shapely.prepare(poly)
        return poly

    def segment_inside(self, p, q) -> bool:
        """Whether the straight segment pq stays inside the domain (to 1e-9 x diameter)."""
        from shapely.geometry import LineString, Point

        p, q = np.asarray(p, float), np.asarray(q, float)
        geom = Point(p) if np.array_equal(p, q) else LineString([p, q])
        return bool(self._prepared_domain.covers(geom))

    @cached_property
    def _descent(self):
        from .descent import MeshDescent

        return MeshDescent(self.mesh, self.coordinates, self.partition.segment_lengths)

    def route(self, start, goal, *, method: str = "mesh", divergence=None, **options):
        """Plan a path from ``start`` to ``goal``, both (x, y) points inside the domain.

        Parameters
        ----------
        start, goal : (x, y)
        method : {"mesh", "descent", "graph", "dijkstra", "astar"}
            ``"mesh"``: greedy descent on the mesh graph (with escapes from discrete local
            minima); ``"descent"``: continuous gradient descent across triangles;
            ``"graph"``: greedy routing on the site graph (:meth:`build_graph`);
            ``"dijkstra"`` / ``"astar"``: shortest paths on the mesh graph (baselines);
            ``"optimal"``: the Euclidean shortest path in the polygon (visibility graph);
            ``"diffusion"``: diffusion-map best-first search (CLL*16);
            ``"full"``: the greedy walk on full Poisson-kernel coordinates (CGH17);
            ``"harmonic"``: harmonic potential descent (options ``variant="green"|"fresh"``,
            ``log_space=True``; see :mod:`divroute.baselines.harmonic`).
        divergence : optional override of the planner's divergence

        Returns
        -------
        PathResult

        Raises
        ------
        OutsideDomainError
            If a point is outside the domain, in a hole or on the boundary.
        """
        from .descent import ROUTE_METHODS

        if method not in ROUTE_METHODS:
            raise ParameterError(f"method must be one of {', '.join(ROUTE_METHODS)}, got "
                                 f"{method!r}")
        _check_route_options(method, options)
        start = self._query_point(start, "start", check=False)
        goal = self._query_point(goal, "goal", check=False)
        self.check_inside(np.stack([start, goal]), what=("start", "goal"))
        div = self._divergence if divergence is None else get_divergence(divergence)
        if method == "diffusion":
            from .baselines.diffusion import DiffusionMap

            if self._diffusion is None:
                self._diffusion = DiffusionMap(self.mesh, self.domain.width)
            tri, _ = self.mesh.locate(np.stack([start, goal]))
            return self._diffusion.route(start, goal, int(tri[0]), int(tri[1]))
        if method == "full":
            return self._route_full(div, start, goal, **options)
        if method == "harmonic":
            from .baselines.harmonic import HarmonicPlanner

            if self._harmonic is None:
                self._harmonic = HarmonicPlanner(self.mesh, HarmonicSolver(self.mesh))
            tri, _ = self.mesh.locate(np.stack([start, goal]))
            return self._harmonic.route(start, goal, int(tri[0]), int(tri[1]), **options)
        if method == "optimal":
            from .baselines.optimal import VisibilityGraph

            if self._visibility is None:
                self._visibility = VisibilityGraph(self.domain, self.segments_inside)
            return self._visibility.route(start, goal)
        if method in ("dijkstra", "astar"):
            from .baselines.graphsearch import MeshSearch

            if self._search is None:
                self._search = MeshSearch(self.mesh)
            tri, _ = self.mesh.locate(np.stack([start, goal]))
            return self._search.search(start, goal, int(tri[0]), int(tri[1]),
                                       heuristic=method == "astar")
        if method == "graph":
            from .routing import route_points

            g = self._require_graph()
            if not (div is g.divergence or div.transform and div.name == g.divergence.name):
                raise ParameterError(f"the routing graph was built for divergence "
                                     f"{g.divergence.name!r}, not {div.name!r}: rebuild it with "
                                     f"build_graph(m, divergence=...)")
            return route_points(g, self.mesh, start, goal, self.segments_inside)
        tri, W = self.mesh.locate(np.stack([start, goal]))
        y = np.maximum(W[1] @ self.coordinates[self.mesh.triangles[tri[1]]], COORD_FLOOR)
        engine = self._descent
        if method == "mesh":
            return engine.route_mesh(div, y, start, goal, int(tri[0]), int(tri[1]),
                                     self.segment_inside)
        return engine.route_descent(div, y, start, goal, int(tri[0]), int(tri[1]),
                                    self.segment_inside, **options)

    def _route_full(self, div, start, goal, *, memory_limit: int | None = FULL_KERNEL_LIMIT):
        """CGH17: the greedy mesh walk on full Poisson-kernel coordinates (one per boundary
        vertex).  Needs about 20 bytes x k x b (the float32 kernel, its float64 copy and
        transform); refuses up front above ``memory_limit``."""
        from .coordinates import full_poisson_kernel
        from .descent import MeshDescent
        from .errors import ResourceLimitError

        if self._full is None:
            k, b = self.n_vertices, len(self.mesh.boundary)
            need = 20 * k * b
            if memory_limit is not None and need > memory_limit:
                raise ResourceLimitError(
                    f"full coordinates need about {need / 2**30:.2f} GiB here ({k:,} vertices "
                    f"x {b:,} boundary vertices), over the limit of "
                    f"{memory_limit / 2**30:.2f} GiB")
            K = full_poisson_kernel(HarmonicSolver(self.mesh), memory_limit=None)
            self._full = MeshDescent(self.mesh, np.ascontiguousarray(K, dtype=np.float64))
        tri, W = self.mesh.locate(np.stack([start, goal]))
        y = np.maximum(W[1] @ self._full.Phi[self.mesh.triangles[tri[1]]], 1e-38)
        r = self._full.route_mesh(div, y, start, goal, int(tri[0]), int(tri[1]),
                                  self.segment_inside)
        r.method = "full"
        return r

    def critical_points(self, target, *, divergence=None):
        """Local minima and saddles of ``d_f(target, .)`` on the mesh (float64 field).

        Returns
        -------
        divroute.critical.CriticalPoints
            ``.minima`` should hold only the vertex nearest the target (Theorem 1 and its
            discrete counterpart); ``.saddles`` typically one per hole (Fig. 4).
        """
        from .critical import critical_points

        return critical_points(self.mesh, self.distance_field(target, divergence=divergence,
                                                              exact=True))

    def _query_point(self, p, what: str, *, check: bool = True) -> NDArray[np.float64]:
        try:
            P = np.asarray(p, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"{what} must be an (x, y) point, got {p!r}") from exc
        if P.shape != (2,):
            raise ParameterError(f"{what} must be an (x, y) point, got shape {P.shape}")
        if not np.all(np.isfinite(P)):
            raise OutsideDomainError(f"{what} ({P[0]}, {P[1]}) is not a finite point")
        if check:
            self.check_inside(P, what=what)
        return P

    # -- the routing graph -------------------------------------------------------------
    graph = None
    _search = None
    _visibility = None
    _harmonic = None
    _full = None
    _diffusion = None

    def segments_inside(self, P, Q) -> NDArray[np.bool_]:
        """Vectorised :meth:`segment_inside` for segments P[i] Q[i]."""
        import shapely

        P, Q = np.asarray(P, float).reshape(-1, 2), np.asarray(Q, float).reshape(-1, 2)
        lines = shapely.linestrings(np.stack([P, Q], axis=1))
        return np.asarray(shapely.covers(self._prepared_domain, lines), dtype=bool)

    def build_graph(self, sites=400, *, method: str = "fps", seed: int | None = None,
                    divergence=None):
        """Build the augmented Delaunay routing graph (paper section 7) and keep it.

        Parameters
        ----------
        sites : int or (m, 2) array
            A number of sites, chosen by ``method`` ("fps": farthest-point, even coverage;
            "random": seeded), or the sites themselves (inside the domain, distinct, >= 2).
        seed : int, optional (default: the build's seed)
        divergence : optional override of the planner's divergence

        Returns
        -------
        divroute.sitegraph.SiteGraph
        """
        from .routing import make_site_graph

        div = self._divergence if divergence is None else get_divergence(divergence)
        seed = self.params.get("seed", 0) if seed is None else _check_seed(seed)
        self.graph = make_site_graph(self.mesh, self.domain, self.coordinates, div, sites,
                                     method=method, seed=seed,
                                     segments_inside=self.segments_inside,
                                     coordinates_at=self.coordinates_at)
        self.params["sites"] = int(self.graph.m)
        self.params["site_method"] = method if not hasattr(sites, "__len__") else "points"
        return self.graph

    def _require_graph(self):
        if self.graph is None:
            raise ParameterError("this model has no routing graph: build it with "
                                 "planner.build_graph(m) or `divroute build ... --sites M`")
        return self.graph

    def check_greedy(self, **options) -> dict:
        """Exhaustive check of property (7) and greedy routing of all pairs (m <= 1000) or a
        seeded sample; see :func:`divroute.routing.check_greedy`."""
        from .routing import check_greedy

        return check_greedy(self._require_graph(), **options)

    def routing_tree(self, target) -> NDArray[np.int64]:
        """Every site's greedy next hop towards ``target`` (a site index, or a point: its
        nearest site); -1 at the target (Fig. 9)."""
        g = self._require_graph()
        t = self._nearest_site(target)
        return g.next_hops(t)

    def _nearest_site(self, p) -> int:
        g = self._require_graph()
        if isinstance(p, (int, np.integer)) and not isinstance(p, bool):
            if not 0 <= int(p) < g.m:
                raise ParameterError(f"site index {p} is out of range 0..{g.m - 1}")
            return int(p)
        P = self._query_point(p, "target")  # a point outside would silently pick a site
        return int(np.argmin(np.linalg.norm(g.points - P, axis=1)))

    def export_table(self, path) -> Path:
        """Write the compact routing table (sites, float32 coordinates, CSR adjacency, edge
        polylines): :func:`divroute.load_table` routes with it, without the mesh."""
        from .routing import table_from_graph

        return table_from_graph(self._require_graph()).save(path)

    # -- files -------------------------------------------------------------------------
    def save(self, path) -> Path:
        """Write the model as a versioned ``.npz`` (atomic; no pickle)."""
        d = self.domain
        holes, hole_off = (
            pack_list(list(d.holes)) if d.holes else (np.zeros((0, 2)), np.zeros(1, np.int64))
        )
        lv, lv_off = pack_list(list(self.mesh.loop_vertices))
        la, _ = pack_list(list(self.mesh.loop_arclength))
        ml, ml_off = pack_list(list(self.mesh.loops.loops))
        p = self.partition
        meta = {
            "params": self.params,  # no timings: equal models give equal bytes
            "domain_name": d.name,
            "partition_rule": p.rule,
            "mesh_info": _jsonable(self.mesh.info),
            "divroute_version": __version__,
        }
        arrays = {
            "domain_outer": d.outer,
            "domain_holes": np.asarray(holes, float).reshape(-1, 2),
            "domain_hole_offsets": hole_off,
            "vertices": self.mesh.vertices,
            "triangles": self.mesh.triangles,
            "loop_vertices": lv,
            "loop_offsets": lv_off,
            "loop_arclength": la,
            "mesh_loops": ml,
            "mesh_loop_offsets": ml_off,
            "partition_loop": p.loop,
            "partition_arclength": p.arclength,
            "partition_points": p.points,
            "partition_loop_lengths": p.loop_lengths,
            "coordinates": self.coordinates,
        }
        if self.graph is not None:
            g = self.graph
            poly, poly_off = pack_list([np.asarray(q) for q in g.polylines])
            # Fixed dtypes, as load() makes them: a loaded and re-saved model is identical.
            arrays.update({"graph_points": np.asarray(g.points, np.float64),
                           "graph_coords": np.asarray(g.coords, np.float32),
                           "graph_edges": np.asarray(g.edges, np.int64),
                           "graph_augmented": np.asarray(g.augmented, bool),
                           "graph_polylines": np.asarray(poly, float).reshape(-1, 2),
                           "graph_polyline_offsets": poly_off,
                           "graph_vertices": np.asarray(g.vertices, np.int64)
                           if g.vertices is not None else np.zeros(0, np.int64)})
            # Build times are a run's, not the model's: leaving them out keeps equal models
            # byte-identical.
            stats = {k: v for k, v in g.stats.items() if not k.endswith("_seconds")}
            meta["graph"] = {"divergence": g.divergence.name, "stats": stats}
        return save_npz(path, MODEL_KIND, MODEL_VERSION, meta, arrays)


def _jsonable(info: dict) -> dict:
    out = {}
    for k, v in info.items():
        if isinstance(v, np.ndarray):
            out[k] = v.tolist()
        elif isinstance(v, (np.integer, np.floating)):
            out[k] = v.item()
        else:
            out[k] = v
    return out


def load(path) -> Planner:
    """Read a model written by :meth:`Planner.save`.

    Raises
    ------
    ModelFileError
        Missing, empty, truncated, corrupt or foreign files, or another version.
    ParameterError
        A path that is not a str or os.PathLike.
    """
    _check_path(path)
    header, a = load_npz(path, MODEL_KIND, (MODEL_VERSION,))
    for key in ("params", "timings", "mesh_info", "graph"):
        if not isinstance(header.get(key, {}), dict):
            raise ModelFileError(f"{path}: corrupt model header ({key} is not a mapping)")
    require(
        a,
        path,
        [
            "domain_outer",
            "domain_holes",
            "domain_hole_offsets",
            "vertices",
            "triangles",
            "loop_vertices",
            "loop_offsets",
            "loop_arclength",
            "mesh_loops",
            "mesh_loop_offsets",
            "partition_loop",
            "partition_arclength",
            "partition_points",
            "partition_loop_lengths",
            "coordinates",
        ],
    )
    # A member that is not .npy data arrives as bytes; complex or string arrays would be cast
    # (with a numpy warning) into nonsense.  Every model array is real: bool, int or float.
    odd = [n for n, v in a.items() if not isinstance(v, np.ndarray) or v.dtype.kind not in "biuf"]
    if odd:
        raise ModelFileError(f"{path}: corrupt model ({odd[0]} is not an array of real numbers)")
    try:
        holes = unpack_list(a["domain_holes"], a["domain_hole_offsets"])
        domain = Domain(a["domain_outer"], holes, name=header.get("domain_name"))
        loops = BoundaryLoops(tuple(unpack_list(a["mesh_loops"], a["mesh_loop_offsets"])))
        lv = unpack_list(a["loop_vertices"].astype(np.int64), a["loop_offsets"])
        la = unpack_list(a["loop_arclength"], a["loop_offsets"])
        info = dict(header.get("mesh_info", {}))
        if "sharp_corners" in info:
            sharp = info["sharp_corners"]
            if not isinstance(sharp, list) or not all(type(v) is int for v in sharp):
                raise ModelFileError(f"{path}: corrupt model (sharp_corners is not a list of "
                                     "vertex indices)")
            info["sharp_corners"] = np.asarray(sharp, dtype=np.int64)
        mesh = Mesh(
            np.asarray(a["vertices"], np.float64),
            np.asarray(a["triangles"], np.int64),
            tuple(lv),
            tuple(la),
            loops,
            info,
        )
        part = Partition(
            a["partition_loop"].astype(np.int64),
            a["partition_arclength"],
            a["partition_points"],
            a["partition_loop_lengths"],
            header.get("partition_rule", "uniform"),
        )
        Phi = np.asarray(a["coordinates"], np.float64)
        k = len(mesh.vertices)
        if (
            Phi.shape != (k, part.n)
            or mesh.triangles.ndim != 2
            or mesh.triangles.shape[1] != 3
            or mesh.triangles.size
            and (mesh.triangles.min() < 0 or mesh.triangles.max() >= k)
        ):
            raise ModelFileError(f"{path}: corrupt model (inconsistent array shapes)")
    except ModelFileError:
        raise
    except (DivrouteError, ValueError, IndexError, TypeError, KeyError, OverflowError) as exc:
        raise ModelFileError(f"{path}: corrupt model ({exc})") from exc
    try:
        planner = Planner(domain, mesh, part, Phi, params=header.get("params", {}),
                          timings=header.get("timings", {}))
    except DivrouteError as exc:  # e.g. an unknown divergence in params
        raise ModelFileError(f"{path}: corrupt model ({exc})") from exc
    if "graph_points" in a:
        from .sitegraph import SiteGraph, site_distances

        try:
            gdiv = get_divergence(header.get("graph", {}).get("divergence", "kl"))
            C = np.asarray(a["graph_coords"], np.float32)
            verts = a["graph_vertices"].astype(np.int64)
            P, E = np.asarray(a["graph_points"], np.float64), a["graph_edges"].astype(np.int64)
            aug = a["graph_augmented"].astype(bool)
            polylines = unpack_list(a["graph_polylines"], a["graph_polyline_offsets"])
            m = len(P)
            # Edges to sites that do not exist would only fail later, inside a route.
            if (P.shape != (m, 2) or C.shape != (m, planner.n_coords) or E.ndim != 2
                    or E.shape[1] != 2 or E.size and (E.min() < 0 or E.max() >= m)
                    or len(aug) != len(E) or len(polylines) != len(E)
                    or len(verts) and (len(verts) != m or verts.min() < 0 or verts.max() >= k)
                    or not (np.isfinite(C).all() and (C >= 0).all() and (C.sum(axis=1) > 0).all())):
                raise ModelFileError(f"{path}: corrupt routing graph (inconsistent arrays)")
            planner.graph = SiteGraph(
                P, C, site_distances(gdiv, C), E, aug, polylines, gdiv,
                verts if len(verts) else None, header.get("graph", {}).get("stats", {}))
        except ModelFileError:
            raise
        except (DivrouteError, ValueError, IndexError, KeyError, TypeError) as exc:
            raise ModelFileError(f"{path}: corrupt routing graph ({exc})") from exc
    return planner


__all__ = ["build", "load", "Planner", "OutsideDomainError"]
