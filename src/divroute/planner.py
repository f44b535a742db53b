"""The Planner facade: build a model from a domain, query distances, save and load it."""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from ._jit import COMPILE_TIME
from ._validate import (
    as_ends,
    as_point,
    as_points,
    check_bool,
    check_choice,
    check_int,
    check_real,
    check_seed,
    is_integer,
    point_text,
)
from .coordinates import COORD_FLOOR, HarmonicSolver
from .divergence import FieldEvaluator, get_divergence, naive_distance
from .domain import Domain, thread_copy
from .errors import (
    DivrouteError,
    DivrouteWarning,
    ModelFileError,
    OutsideDomainError,
    ParameterError,
)
from .laplacian import negative_cotangent_weights
from .locate import _surely_inside
from .maps import resolve_domain
from .mesh import (
    GUARD_FRACTION,
    MAX_VERTICES,
    MIN_VERTICES,
    Mesh,
    mesh_spacing,
    simplified_loops,
    triangulate,
)
from .partition import BASES, RULES, Partition, basis_values, make_partition
from .path import PathResult
from .progress import as_progress
from .query import LazyCache, PerThread, Query, Workspace
from .taut import leaving_segment
from .taut import taut as pull_taut

MIN_COORDS = 3
#: A mesh this many times larger than the vertices asked for is warned about.
OVERSHOOT = 3.0


#: Mesh vertices ``build`` aims at when given no count (more on maps with long boundaries).
DEFAULT_VERTICES = 200_000

#: Coordinates used when ``build`` is given none, the margin over the loop count, and the
#: most the default gives (maps with more loops group small obstacles: rule "clusters").
DEFAULT_COORDS = 30
EXTRA_COORDS = 20
MAX_DEFAULT_COORDS = 100


def default_coords(domain: Domain) -> int:
    """The default number of reduced coordinates for ``domain``.

    Rule: ``min(max(30, loops + 20), 100)`` where loops = 1 + holes.  A domain with up to 9
    holes gets the paper's 30; a map with dozens of obstacles one coordinate per obstacle
    plus 20 that the loops share in proportion to their lengths (partition rule "uniform"
    gives each loop a segment of its own); from 79 holes (80 loops) on, 100.  From 100 holes
    (101 loops) on, the loops outnumber the coordinates and the small obstacles are grouped by
    proximity (rule "clusters", :mod:`divroute.partition`, :func:`default_partition`), so n
    stays bounded however many obstacles there are.
    """
    return min(max(DEFAULT_COORDS, len(domain.loops) + EXTRA_COORDS), MAX_DEFAULT_COORDS)


def default_partition(domain: Domain, coords: int) -> str:
    """The rule ``partition="auto"`` picks: "uniform" when every loop can have a segment of
    its own (coords >= loops), else "clusters"."""
    return "uniform" if coords >= len(domain.loops) else "clusters"


def build(
    domain,
    *,
    vertices: int | None = None,
    coords: int | None = None,
    partition: str = "auto",
    basis: str = "box",
    width: float | None = None,
    divergence="kl",
    seed: int = 0,
    max_segment_length: float | None = None,
    min_angle: float = 25.0,
    backend: str = "auto",
    sites=None,
    site_method: str | None = None,
    map_options: dict | None = None,
    progress=False,
) -> Planner:
    """Build a planner: mesh, factor, solve the reduced coordinates.

    Parameters
    ----------
    domain : Domain, gallery name, shapely geometry, GeoJSON dict, WKT string or file path
    vertices : int, optional
        Target number of mesh vertices k (reached within 15 % where the domain allows;
        features narrower than the spacing force more, with a :class:`DivrouteWarning`
        past `OVERSHOOT` times the target).  Default (None): 200,000,
        raised on maps whose boundary alone would take more than half of them (its vertices,
        or its length over the mesh spacing, whichever is more) until it takes half at most
        (a 512^2 grid with 30 % blocked cells has 245,880 boundary vertices; a maze of
        corridors 2 cells wide had 175 interior vertices of 160,217), at most the largest
        k allowed.
    coords : int, optional
        Number n of reduced coordinates (>= 3, Theorem 1); with ``partition="edges"`` a lower
        bound (one segment per polygon edge at least).  Default (None): see
        :func:`default_coords` -- 30, grown to cover every boundary loop on maps with many
        obstacles.
    partition : {"auto", "uniform", "edges", "clusters"}
        Boundary partition rule, see :mod:`divroute.partition`; "auto" (the default) is
        "uniform" when every loop can have a segment of its own, else "clusters"
        (:func:`default_partition`).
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
        (chosen by ``site_method``: ``"fps"`` even coverage, the default, or ``"random"``,
        seeded), or on these points (no ``site_method`` then).
    map_options : dict, optional
        Options of :func:`divroute.maps.read_domain` (``inflate``, ``simplify``,
        ``min_hole_area``, ``unknown``, ``water``, ``component``) when ``domain`` is a map
        or polygon file; ``component`` also picks a part of a geometry given in memory.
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
    if map_options is not None and not isinstance(map_options, Mapping):
        raise ParameterError(f"map_options must be a dict of read_domain's options, got "
                             f"{type(map_options).__name__}")
    # The numbers are checked before the domain is read (a long job for a large map).
    if width is not None and not check_real(width, "basis width", what="a positive number",
                                            finite=True) > 0:
        raise ParameterError(f"basis width must be a positive number, got {width!r}")
    if max_segment_length is not None and not check_real(
            max_segment_length, "max_segment_length", what="> 0", finite=True) > 0:
        raise ParameterError(f"max_segment_length must be > 0, got {max_segment_length!r}")
    dom = resolve_domain(domain, **(map_options or {}))
    # Moving AI maps count rows downwards; a model built from one remembers it for plots.
    y_down = isinstance(domain, (str, Path)) and Path(str(domain)).suffix.lower() == ".map"
    if coords is None:
        coords = default_coords(dom)
    coords = check_int(coords, "coords")
    if coords < MIN_COORDS:
        raise ParameterError(
            f"coords must be at least {MIN_COORDS} (Theorem 1 needs n >= 3), got {coords}"
        )
    check_choice(partition, "partition", ("auto", *RULES))
    check_choice(basis, "basis", BASES)
    # Options that would be ignored are refused: a width without a basis that has one, a
    # segment length without the edges rule, a site method or bad sites found only after
    # the long build.
    if width is not None and basis == "box":
        raise ParameterError("width applies to the tent and gaussian bases; the box basis "
                             "has none (give basis='tent' or 'gaussian', or no width)")
    if max_segment_length is not None and partition != "edges":
        raise ParameterError(f"max_segment_length applies to partition='edges' only, got "
                             f"partition={partition!r}")
    from .sitegraph import SITE_METHODS

    if site_method is not None:
        check_choice(site_method, "site method", SITE_METHODS)
    if sites is not None:
        _check_sites_early(sites, dom, site_method)
    if partition == "auto":
        partition = default_partition(dom, coords)
    auto = vertices is None
    vertices = DEFAULT_VERTICES if auto else check_int(vertices, "vertices")
    if not MIN_VERTICES <= vertices <= MAX_VERTICES:
        raise ParameterError(f"vertices must be between {MIN_VERTICES} and {MAX_VERTICES:,}, "
                             f"got {vertices:,}")
    if (not auto and isinstance(sites, (int, np.integer)) and not isinstance(sites, bool)
            and sites >= vertices):
        # Sites are interior mesh vertices: found only after the whole build before.
        raise ParameterError(f"sites: {int(sites):,} sites exceed the mesh's {vertices:,} "
                             "vertices (its interior mesh vertices are fewer; vertices=...)")
    check_seed(seed)
    div = get_divergence(divergence)
    t_start = time.perf_counter()
    spacing = mesh_spacing(dom.area, int(vertices))
    loops = simplified_loops(dom, spacing)
    # Nothing simplified away at this spacing: nothing at a finer one either (Douglas-Peucker
    # keeps a vertex farther than its tolerance from the chord, and the tolerance shrinks
    # with the spacing), so the loops stay; on a grid map, whose corners are all right
    # angles, that saves a simplification and validity check (about 1 s) a round below.
    whole = sum(len(L) for L in loops.loops) == sum(len(L) for L in dom.loops)
    for _ in range(8 if auto else 0):
        # The boundary's vertices once its edges are split to the spacing: in a maze of
        # narrow corridors nearly every vertex, leaving no interior (sites, descent).
        boundary = max(sum(len(L) for L in loops.loops), int(loops.lengths.sum() / spacing))
        if not (boundary > vertices / 2 and vertices < MAX_VERTICES):
            break
        vertices = min(MAX_VERTICES, 2 * boundary)
        spacing = mesh_spacing(dom.area, int(vertices))
        if not whole:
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
    if mesh.n_vertices > OVERSHOOT * vertices:
        warnings.warn(
            f"the mesh has {mesh.n_vertices:,} vertices, {mesh.n_vertices / vertices:.1f}x "
            f"vertices={int(vertices):,}: features narrower than its spacing ({spacing:.3g}: "
            "narrow passages, short boundary edges) force smaller triangles; simplify or "
            "widen them, or expect the time and memory of the larger mesh",
            DivrouteWarning, stacklevel=2)
    with prog.step("factorising the Laplacian"):
        solver = HarmonicSolver(mesh, backend=backend)
    neg_edges, _ = negative_cotangent_weights(mesh.vertices, mesh.triangles)
    mesh.info["negative_cotangent_weights"] = int(len(neg_edges))
    if len(neg_edges):
        prog.message(f"note: {len(neg_edges)} mesh edges have negative cotangent weights "
                     "(Triangle left an obtuse angle opposite them, next to the boundary); a "
                     "mesh with more vertices usually has none")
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
        "divergence": div.name if div.is_builtin else "custom",  # the function: in the file
        "seed": int(seed),
        "max_segment_length": max_segment_length,
        "min_angle": min_angle,
        "backend": solver.backend,
    }
    if y_down:
        from .maps.movingai import map_size

        params["y_down"] = True
        params["map_size"] = list(map_size(domain))  # (width, height): scenarios must match
        params["map_file"] = Path(domain).name  # and, by a warning, name it
    planner = Planner(dom, mesh, part, Phi, params=params, timings=timings, divergence=div)
    # The harmonic and full baselines solve with this factor too: keep it (not saved).
    planner._engines.get("solver", lambda: solver)
    if sites is not None:
        with prog.step("routing graph"):
            planner.build_graph(sites, method=site_method)
    return planner


def _check_sites_early(sites, dom, method=None) -> None:
    """Refuse a bad ``sites`` argument of :func:`build` before the build, not after it."""
    from .sitegraph import check_site_count, check_sites

    if isinstance(sites, (int, np.integer)) and not isinstance(sites, bool):
        check_site_count(sites)
    else:
        _no_site_choice(sites, method, None, method_name="site_method")
        check_sites(sites, dom)


def _no_site_choice(sites, method, seed, *, method_name: str = "method") -> None:
    """Refuse a site method or seed given with the sites themselves (points: anything else
    is left to the sites' own check, which names it): they choose sites by number."""
    if not isinstance(sites, (list, tuple)) and np.ndim(sites) == 0:
        return
    given = [n for n, v in ((method_name, method), ("seed", seed)) if v is not None]
    if given:
        verb, them = ("chooses", "it") if len(given) == 1 else ("choose", "them")
        raise ParameterError(f"{' and '.join(given)} {verb} sites by number; given the sites "
                             f"themselves, leave {them} out")


def _custom_key(div):
    """The field cache's key of a custom divergence: the Divergence itself (equal for one f),
    or its id where a field of it cannot be hashed."""
    try:
        hash(div)
    except TypeError:
        return f"custom-{id(div)}"
    return ("custom", div)


def _get_method(name):
    """divroute.methods.get_method, imported on first use (the methods import this module's
    neighbours), then kept."""
    global _GET_METHOD
    if _GET_METHOD is None:
        from .methods import get_method

        _GET_METHOD = get_method
    return _GET_METHOD(name)


_GET_METHOD = None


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
        divergence=None,
    ):
        self.domain = domain
        self.mesh = mesh
        self.partition = partition
        self.coordinates = coordinates
        self.params = dict(params)
        self.timings = dict(timings or {})
        self._init_caches()
        # The default divergence: given, or the built-in that params name.  A custom f is
        # never guessed (params only say "custom"): it must be given.
        if divergence is None:
            name = self.params.get("divergence", "kl")
            if name == "custom":
                raise ParameterError("params name a custom divergence: pass its function "
                                     "as divergence=")
            divergence = name
        self._divergence = get_divergence(divergence)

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
        """Bytes held by the model: the coordinates, the mesh and its topology, the stored
        field transforms and every engine built so far (the walk's float64 transform, the
        full kernel, the diffusion embedding, the visibility graph, ...), plus the calling
        thread's workspace if it has one.  The Cholesky factor, kept from the build for the
        harmonic and full baselines, is not counted.  A model just loaded holds none of the
        engines: they are built by the first query of each method."""
        total = self.coordinates.nbytes + self.mesh.vertices.nbytes + self.mesh.triangles.nbytes
        cached = self.mesh.__dict__  # the mesh's topology and gradients, once built
        total += int(getattr(cached.get("topology"), "nbytes", 0))
        total += int(getattr(cached.get("barycentric_gradients"), "nbytes", 0))
        total += sum(f.nbytes for f in self._fields.values())
        total += sum(int(getattr(e, "nbytes", 0)) for e in self._engines.values())
        ws = self._workspaces.peek()  # asking must not make one
        return int(total + (ws.nbytes if ws is not None else 0))

    def __repr__(self) -> str:
        name = self.domain.name or "domain"
        return (
            f"<Planner {name}: k={self.n_vertices:,} vertices, n={self.n_coords} coords, "
            f"{len(self.mesh.boundary):,} boundary vertices, {self.params.get('basis')} "
            f"basis, {self._divergence.name}, {self.memory_bytes / 2**20:.1f} MiB>"
        )

    # -- sharing: threads and processes ---------------------------------------------------
    def _init_caches(self) -> None:
        self._fields = LazyCache()    # divergence key -> FieldEvaluator
        self._engines = LazyCache()   # engine name -> what a route method prepared
        self._workspaces = PerThread(lambda: Workspace(self.n_vertices))

    def __getstate__(self) -> dict:
        """The model without its caches (engines, fields, workspaces, the factor): they are
        rebuilt on demand, so a planner pickles small and Dask can ship it."""
        # (The mesh leaves its own caches behind: Mesh.__getstate__.)
        return {k: v for k, v in self.__dict__.items()
                if k not in ("_fields", "_engines", "_workspaces")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._init_caches()

    def workspace(self) -> Workspace:
        """The calling thread's scratch for queries (made on first use)."""
        return self._workspaces.get()

    def engine(self, key: str, factory):
        """What a route method prepared for this model under ``key``, built by ``factory()``
        once (concurrent first uses wait for one build)."""
        return self._engines.get(key, factory)

    def peek_engine(self, key: str):
        return self._engines.peek(key)

    def solver(self) -> HarmonicSolver:
        """The factored Laplacian: the build's, or factored once after a load."""
        return self.engine("solver", lambda: HarmonicSolver(self.mesh))

    # -- queries -----------------------------------------------------------------------
    def _div(self, divergence):
        return self._divergence if divergence is None else get_divergence(divergence)

    def field_evaluator(self, divergence=None) -> FieldEvaluator:
        """The (cached) fast one-to-all evaluator for a divergence."""
        div = self._div(divergence)
        # A custom divergence by its value (its f, f0 and f*(0)): one field per function,
        # whether it came from get_divergence's memo or from a model file's description.
        key = div.name if div.transform else _custom_key(div)
        return self._fields.get(key, lambda: FieldEvaluator(
            self.coordinates, div, segment_lengths=self.partition.segment_lengths))

    def coordinates_at(self, points: ArrayLike) -> NDArray[np.float64]:
        """Reduced coordinates at arbitrary points (barycentric interpolation), (N, n).

        A single point ``(x, y)`` gives an (n,) vector.  Points outside the mesh raise
        :class:`OutsideDomainError`.
        """
        P, single = as_points(points)
        tri, W = self.mesh.locate(P)
        out = np.einsum("ij,ijk->ik", W, self.coordinates[self.mesh.triangles[tri]])
        np.maximum(out, 0.0, out=out)
        return out[0] if single else out

    def target_coordinates(self, target) -> NDArray[np.float64]:
        """Coordinates of a target given as an interior vertex's index or an (x, y) point
        inside (a boundary vertex is refused as a point on the boundary is: its coordinates
        are those of its segment alone, and its field vanishes along that whole segment)."""
        if is_integer(target):
            i = int(target)
            if not 0 <= i < self.n_vertices:
                raise ParameterError(f"vertex index {i} is out of range 0..{self.n_vertices - 1}")
            if self.mesh.is_boundary[i]:
                x, y = self.mesh.vertices[i]
                raise OutsideDomainError(f"vertex {i} {point_text(x, y)} is a boundary vertex: "
                                         "a target is an interior vertex or a point inside")
            return self.coordinates[i]
        # Numbers only, as route takes its ends (text and bools are mistakes).
        P = as_point(target, "target", "a vertex index or an (x, y) point")
        self.check_inside(P)
        y = self.coordinates_at(P)
        return np.maximum(y, COORD_FLOOR)

    def _geometry(self, grow: str):
        """The calling thread's prepared copy of the domain's polygon: ``"exact"``, or grown
        by 1e-9 of its diameter (``"tight"``: rounding on the boundary counts as inside).
        The polygons are made once; each thread prepares a copy of its own
        (:func:`divroute.domain.thread_copy`)."""
        def make():
            return self.domain.to_shapely() if grow == "exact" else self.domain.grown(0.0)

        base = self._engines.get(("polygon", grow), make)
        return self.workspace().cached(("geometry", grow), lambda: thread_copy(base))

    def check_inside(self, point: ArrayLike, *, what="point") -> None:
        """Raise OutsideDomainError unless the points are strictly inside the domain.

        ``what`` names the point in the message (a string, or one name per point).
        """
        import shapely

        P, _ = as_points(point, what if isinstance(what, str) else "points")
        finite = np.isfinite(P).all(axis=1)
        if not finite.all():
            i = int(np.flatnonzero(~finite)[0])
            name = what if isinstance(what, str) else what[i]
            raise OutsideDomainError(f"{name} ({P[i, 0]}, {P[i, 1]}) is not a finite point")
        inside = shapely.contains_xy(self._geometry("exact"), P[:, 0], P[:, 1])
        if not np.all(inside):
            i = int(np.flatnonzero(~inside)[0])
            x, y = P[i]
            name = what if isinstance(what, str) else what[i]
            raise OutsideDomainError(f"{name} {point_text(x, y)} is "
                                     f"{self.domain.where_outside(P[i])} the domain (or in a hole)")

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
        div = self._div(divergence)
        exact = check_bool(exact, "exact")
        if exact:
            return naive_distance(div, y, self.coordinates, self.partition.segment_lengths)
        return self.field_evaluator(div).field(y)

    def distance(self, target, points, *, divergence=None) -> NDArray[np.float64]:
        """Exact (float64) ``d_f(target, z)`` for a few points z.

        ``points``: an (N, 2) array or one (x, y) pair, of any numbers, as ``route`` and
        ``distance_field`` read points (integers too: ``(3, 4)`` is the point (3, 4)); or
        mesh vertex indices, a scalar or a 1-D integer array of another length than 2 (two
        vertices: ``[[i], [j]]``)."""
        y = self.target_coordinates(target)
        div = self._div(divergence)
        try:
            pts = np.asarray(points)
        except (TypeError, ValueError):  # ragged: as_points names it
            pts = None
        index = pts is not None and pts.dtype.kind in "iu" and (
            pts.ndim == 0 or (pts.ndim == 1 and len(pts) != 2)
            or (pts.ndim == 2 and pts.shape[1] == 1))
        if index:
            pts = pts.reshape(-1) if pts.ndim == 2 else pts  # vertex indices as a column
            if pts.size and (pts.min() < 0 or pts.max() >= self.n_vertices):
                bad = int(pts.min() if pts.min() < 0 else pts.max())
                raise ParameterError(f"vertex index {bad} is out of range "
                                     f"0..{self.n_vertices - 1}")
            Z = self.coordinates[pts]
        else:  # points, integers too
            Z = self.coordinates_at(points)
        return naive_distance(div, y, np.atleast_2d(Z), self.partition.segment_lengths)

    # -- paths -------------------------------------------------------------------------
    def segment_inside(self, p, q) -> bool:
        """Whether the straight segment pq stays inside the domain (to 1e-9 x diameter)."""
        ends = []
        for name, point in (("p", p), ("q", q)):
            P, single = as_points(point, name)
            if not single:
                raise ParameterError(f"{name} must be an (x, y) point, got shape "
                                     f"{np.shape(point)}")
            ends.append(P)
        return bool(self.segments_inside(*ends)[0])

    def segments_inside(self, P, Q) -> NDArray[np.bool_]:
        """Vectorised :meth:`segment_inside` for segments P[i] Q[i] (a point where P[i] ==
        Q[i])."""
        import shapely

        (P, _), (Q, _) = as_points(P, "P"), as_points(Q, "Q")
        if len(P) != len(Q):
            raise ParameterError(f"P and Q must have one point per segment, got {len(P)} and "
                                 f"{len(Q)}")
        lines = shapely.linestrings(np.stack([P, Q], axis=1))
        return np.asarray(shapely.covers(self._geometry("tight"), lines), dtype=bool)

    def path_inside(self, points) -> bool:
        """Whether a polyline stays inside the domain, up to the mesh's documented departure
        from it (1 % of the mesh spacing, where the meshed boundary simplifies the domain's)
        and rounding: the check every route's path passes, a trace through the navmesh
        (:func:`divroute.taut.leaving_segment`)."""
        return leaving_segment(self.navmesh(), points) < 0

    def navmesh(self):
        """The coarse triangulation of the domain's rings (no Steiner points) that paths are
        pulled taut and checked in (:mod:`divroute.taut`); built once, in milliseconds.

        It allows the mesh's departure from the domain (1 % of its spacing, the mesher's
        simplification).  The domain's rings, not the mesh's: a pocket of the boundary
        narrower than that simplification is cut off from the mesh, and a route from a
        point in it, pulled taut in the mesh's rings, ran straight through the pocket's
        walls (a QA sweep: mesh, descent and A* routes outside the domain, shorter than
        ``optimal``)."""
        from .mesh import SIMPLIFY_FRACTION
        from .navmesh import coarse_triangulation

        def make():
            departure = SIMPLIFY_FRACTION * float(self.mesh.info.get("spacing", 0.0))
            return coarse_triangulation(self.domain, departure=departure)

        return self.engine("navmesh", make)

    def route(self, start, goal, *, method: str = "mesh", divergence=None, taut: bool = True,
              **options):
        """Plan a path from ``start`` to ``goal``, both (x, y) points inside the domain.

        Parameters
        ----------
        start, goal : (x, y)
        method : str
            A name in :data:`divroute.methods.METHODS`: ``"mesh"`` (greedy descent on the
            mesh graph, escaping discrete local minima), ``"descent"`` (continuous gradient
            descent across triangles; option ``max_steps``), ``"graph"`` (greedy routing on
            the site graph, :meth:`build_graph`), the baselines ``"dijkstra"`` /
            ``"astar"`` (mesh graph), ``"optimal"`` (the Euclidean shortest path),
            ``"harmonic"`` (options ``variant="green"|"fresh"``, ``log_space=True``),
            ``"full"`` (CGH17, option ``memory_limit``) and ``"diffusion"`` (CLL*16).
        divergence : optional override of the planner's divergence
        taut : bool
            Pull the method's path taut inside its homotopy class (:mod:`divroute.taut`):
            the shortest path that goes around the obstacles the way the method's path
            does.  The method's own path stays in ``raw_points`` / ``raw_length``.
        **options : the method's options (unknown names are refused)

        Returns
        -------
        PathResult
            ``seconds`` is measured the same way for every method: from the checks of the
            points to the result, without the method's one-off preparation (engines built on
            first use; ``timings["prepare_<method>"]``).  ``reached`` is False, with
            ``info["reason"]``, when a path would leave the domain.

        Raises
        ------
        OutsideDomainError
            If a point is outside the domain, in a hole or on the boundary.
        """
        strategy = _get_method(method)
        opts = strategy.options(options)
        taut = check_bool(taut, "taut") and strategy.tautens
        t0 = time.perf_counter()
        ws = self.workspace()
        polygon = ws.cached(_READY, self._prepare_thread)
        nav = self._engines.peek("navmesh") or self.navmesh()
        ready = time.perf_counter() - t0  # this thread's first query builds its caches
        c_ready = COMPILE_TIME.total
        ends = as_ends(start, goal)
        start, goal = ends[0], ends[1]
        # Finite already (as_ends).  Strictly inside a triangle of the navmesh of the
        # domain's rings, by far more than rounding: inside (compiled, 1 us); else the exact
        # polygon test decides (the ufunc itself: the polygon is prepared, which
        # shapely.contains_xy ensures), the message from check_inside.
        if not _surely_inside(*nav.inside_args, ends):
            inside = shapely.lib.contains_xy(polygon, ends[:, 0], ends[:, 1])
            if not (inside[0] and inside[1]):
                self.check_inside(ends, what=("start", "goal"))
        # Checked for every method, used by those with uses_divergence (a service's page sends
        # its standing divergence with every route, whatever the method).
        div = self._div(divergence)
        strategy.check(self, div)
        c1 = COMPILE_TIME.total
        t1 = time.perf_counter()
        strategy.prepare(self, opts, div)
        prepared = time.perf_counter() - t1
        c_prepared = COMPILE_TIME.total - c1  # within prepared already
        prepared += ready
        if start[0] == goal[0] and start[1] == goal[1]:
            # Already there: the one-point path, for every method, raw or taut (a method's
            # own path would go out to a mesh vertex or a site and back).
            result = PathResult(points=start[None].copy(), length=0.0, hops=0, evaluated=0,
                                stuck=0, seconds=0.0, reached=True, method=method)
        else:
            q = Query.locate(self.mesh, self.coordinates, start, goal, div, ends=ends)
            if taut:
                result, pulled = strategy.solve_taut(self, q, ws, opts, nav)
            else:
                result, pulled = strategy.solve(self, q, ws, opts), False
            result.method = method
            if not pulled:
                if strategy.tautens and result.reached and any(q.in_sliver):
                    self._through_sliver(q, result)
                if result.reached:
                    self._check_and_pull(nav, result, taut)
        # The compiled code a route's steps load on their first call in the process (10-30
        # ms a kernel: the raw path's check, a method's own search) is set-up too, left out
        # as the preparation is (a QA sweep: a first raw route took 18.6 ms, the next 0.3).
        loaded = COMPILE_TIME.total - c_ready - c_prepared
        first_use = prepared - ready + loaded
        if first_use > 1e-3:
            self.timings.setdefault(f"prepare_{method}", first_use)
        result.seconds = time.perf_counter() - t0 - prepared - loaded
        return result

    def _through_sliver(self, q, result) -> None:
        """A route from (or to) a point of the domain's thin sliver outside the meshed
        boundary (a pocket narrower than the mesher's simplification) goes first to where
        the mesh located it, on the mesh's boundary, so that its first leg does not cut
        through the pocket's walls; pulled taut in the domain's rings it then leaves the
        pocket through its mouth (a QA sweep: mesh routes ran outside the domain there,
        shorter than ``optimal``)."""
        P = result.points
        if len(P) < 2:
            return
        head, tail = P[:1], P[-1:]
        if q.in_sliver[0]:
            on = self.mesh.onto_triangle(q.start_tri, q.start)
            if not (np.array_equal(on, P[0]) or np.array_equal(on, P[1])):
                head = np.concatenate([head, on[None]])
        if q.in_sliver[1]:
            on = self.mesh.onto_triangle(q.goal_tri, q.goal)
            if not (np.array_equal(on, P[-1]) or np.array_equal(on, P[-2])):
                tail = np.concatenate([on[None], tail])
        if len(head) + len(tail) > 2:
            from .path import polyline_length

            result.points = np.concatenate([head, P[1:-1], tail])
            result.length = polyline_length(result.points)
            if result.raw_points is P:  # still the method's path: it starts at the point
                result.raw_points, result.raw_length = result.points, result.length

    @staticmethod
    def _check_and_pull(nav, result, taut: bool) -> None:
        """Check that a route stays inside the domain and pull it taut, in one trace through
        the navmesh (:mod:`divroute.taut`): a path that leaves the domain by more than the
        mesh's documented departure from it (1 % of its spacing) is not ``reached``
        (``info["reason"]``).  The taut path lies in the triangles the route passed, so
        inside too; it replaces the route's, which stays in ``raw_points``."""
        if taut:
            try:
                P, info = pull_taut(nav, result.points)
            except OutsideDomainError:
                P = None
            if P is not None:
                result.raw_points, result.raw_length = result.points, result.length
                result.points, result.length = P, info["length"]
                return
        elif leaving_segment(nav, result.points) < 0:
            return
        result.reached = False
        result.info["reason"] = "the path leaves the domain"

    def prepare(self, methods=("mesh", "descent", "graph")) -> float:
        """Build now what the first route of each of ``methods`` would build: the point
        locator, the topology and the navmesh, the calling thread's workspace, each method's
        engines (the walk's float64 transform, the graph's catchment), the barycentric
        gradients (descent), and the compiled kernels, loaded by one route per method (two
        sites of the routing graph for ``"graph"``, else two interior mesh vertices a few
        edges apart; its result is dropped).  Methods that cannot run here (no routing
        graph, a divergence without a transform) are skipped.  Returns the seconds it took,
        also kept in ``timings["prepare"]``."""
        import collections
        import threading

        from .methods.walks import prepare_walk

        if isinstance(methods, str):  # one method by name, not its letters
            methods = (methods,)
        try:
            methods = tuple(methods)
        except TypeError:
            raise ParameterError(f"methods must be method names, got {methods!r:.60}") from None
        for name in methods:
            _get_method(name)  # an unknown name is refused, naming the methods
        t0 = time.perf_counter()
        # Strategy: the walk's transform (numpy: a logarithm of k x n values for KL), the
        # topology and the gradients (compiled) release the GIL, so a second thread makes
        # them while this one makes the point locator (compiled too), its workspace, polygon
        # and the navmesh, and loads the compiled code of the graph's route, which needs no
        # topology; then this one takes those of the three the second has not started
        # (where fresh memory is slow to come, each takes a while), and the walks' routes
        # follow once all are made.
        failed: list = []
        walks = bool({"mesh", "descent"} & set(methods))
        jobs = collections.deque()
        if walks and self._divergence.transform is not None:
            jobs.append(lambda: prepare_walk(self, self._divergence))
        jobs.append(lambda: self.mesh.topology)
        if "descent" in methods:
            jobs.append(lambda: self.mesh.barycentric_gradients)

        def work():
            while jobs:
                try:
                    job = jobs.popleft()
                except IndexError:  # the other thread took the last one
                    return
                job()

        def warm(method, a, b):
            try:
                # Its result is dropped: a corrupt file's degenerate triangle may make NaNs
                # here, and is refused where it matters (the route's own checks).
                with np.errstate(all="ignore"):
                    self.route(a, b, method=method)
            except DivrouteError:  # e.g. a custom divergence: nothing to warm
                pass

        def background():
            try:
                work()
            except BaseException as exc:  # noqa: BLE001 - raised again on this thread
                failed.append(exc)

        helper = threading.Thread(target=background, name="divroute-prepare", daemon=True)
        helper.start()
        try:
            # This thread's _READY without the topology, which the graph needs not.
            self.workspace().cached(_READY, lambda: self._prepare_thread(topology=False))
            self.navmesh()
            if "graph" in methods and self.graph is not None:
                warm("graph", *self.graph.points[:2])
            work()
        finally:
            helper.join()
        if failed:
            raise failed[0]
        # Two interior vertices a few edges apart: short routes load the kernels.
        inner = ~self.mesh.is_boundary
        topo = self.mesh.topology
        first = np.flatnonzero(inner)[:1]
        ring = first
        for _ in range(4):
            ring = np.unique(np.concatenate([ring] + [topo.neighbours(v) for v in ring]))
        far = [int(v) for v in ring if inner[v] and v != first[0]] if len(first) else []
        if far:
            a, b = self.mesh.vertices[[int(first[0]), far[-1]]]
            for method in methods:
                if method != "graph":
                    warm(method, a, b)
        self.timings["prepare"] = time.perf_counter() - t0
        return self.timings["prepare"]

    def _prepare_thread(self, *, topology: bool = True):
        """What every query needs, built on first use: the mesh's point locator and
        topology (which :meth:`prepare` leaves to another thread), and this thread's
        workspace and prepared polygon, which it returns (a route keeps it in the workspace
        under ``_READY``)."""
        self.workspace()
        m = self.mesh
        if topology:
            m.topology  # noqa: B018 - cached on first use
        m.locator  # noqa: B018
        return self._geometry("exact")

    def evaluated_vertices(self, method: str, result) -> NDArray[np.int64] | None:
        """The mesh vertices (sites, for ``"graph"``) whose distance this thread's latest
        ``method`` query computed, for figures; None where a method evaluates something
        else (descent: points in triangles; optimal: visibility nodes)."""
        from .methods import get_method

        return get_method(method).evaluated_vertices(self, self.workspace(), result)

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

    # -- the routing graph -------------------------------------------------------------
    graph = None

    def build_graph(self, sites=400, *, method: str | None = None, seed: int | None = None,
                    divergence=None, initial: str = "voronoi"):
        """Build the augmented Delaunay routing graph (paper section 7) and keep it.

        Parameters
        ----------
        sites : int or (m, 2) array
            A number of sites, chosen by ``method`` ("fps", the default: farthest-point,
            even coverage; "random": seeded), or the sites themselves (inside the domain,
            distinct, >= 2; no ``method`` or ``seed`` then).
        seed : int, optional (default: the build's seed)
        divergence : optional override of the planner's divergence
        initial : {"voronoi", "delaunay"}
            The graph the augmentation starts from: the dual of the sites' geodesic Voronoi
            diagram on the mesh (default), or the straight Delaunay edges inside the domain
            (the paper's); see :mod:`divroute.sitegraph`.

        Returns
        -------
        divroute.sitegraph.SiteGraph
        """
        from .routing import make_site_graph

        div = self._div(divergence)
        _no_site_choice(sites, method, seed)  # (a number of sites passes)
        method = "fps" if method is None else method
        seed = self.params.get("seed", 0) if seed is None else check_seed(seed)
        self.graph = make_site_graph(self.mesh, self.domain, self.coordinates, div, sites,
                                     method=method, seed=seed,
                                     coordinates_at=self.coordinates_at,
                                     segment_lengths=self.partition.segment_lengths,
                                     initial=initial)
        self.params["sites"] = int(self.graph.m)
        self.params["initial_graph"] = initial
        self.params["site_method"] = method if not hasattr(sites, "__len__") else "points"
        return self.graph

    def require_graph(self):
        """The routing graph, or a ParameterError saying how to build one."""
        if self.graph is None:
            raise ParameterError("this model has no routing graph: build it with "
                                 "planner.build_graph(m) or `divroute build ... --sites M`")
        return self.graph

    def check_greedy(self, *, route_limit: int = 1000, samples: int = 200_000,
                     seed: int = 0) -> dict:
        """Exhaustive check of property (7) and greedy routing of all pairs (m <= 1000) or a
        seeded sample; see :func:`divroute.routing.check_greedy`."""
        from ._validate import check_int
        from .routing import check_greedy

        for value, name in ((route_limit, "route_limit"), (samples, "samples"), (seed, "seed")):
            check_int(value, name, minimum=0)
        return check_greedy(self.require_graph(), route_limit=route_limit, samples=samples,
                            seed=seed)

    def routing_tree(self, target) -> NDArray[np.int64]:
        """Every site's greedy next hop towards ``target`` (a site index, or a point: its
        nearest site); -1 at the target (Fig. 9)."""
        g = self.require_graph()
        return g.next_hops(self._nearest_site(target))

    def _nearest_site(self, p) -> int:
        g = self.require_graph()
        if is_integer(p):
            if not 0 <= int(p) < g.m:
                raise ParameterError(f"site index {p} is out of range 0..{g.m - 1}")
            return int(p)
        P = as_point(p, "target")
        self.check_inside(P, what="target")  # a point outside would silently pick a site
        return int(np.argmin(np.linalg.norm(g.points - P, axis=1)))

    def export_table(self, path) -> Path:
        """Write the compact routing table (sites, float32 coordinates, CSR adjacency, edge
        polylines): :func:`divroute.load_table` routes with it, without the mesh."""
        from .routing import table_from_graph

        return table_from_graph(self.require_graph(), self.domain).save(path)

    # -- files -------------------------------------------------------------------------
    def save(self, path) -> Path:
        """Write the model as a versioned ``.npz`` (atomic; no pickle; the format and its
        versions: :mod:`divroute.schema`).  A custom divergence is saved by its function's
        importable name; a lambda or a local function is refused (ParameterError)."""
        from . import schema

        return schema.save_model(self, path)

    @classmethod
    def _from_parts(cls, parts) -> Planner:
        """A planner from what :func:`divroute.schema.read_model` read."""
        planner = cls(parts.domain, parts.mesh, parts.partition, parts.coordinates,
                      params=parts.params, divergence=parts.divergence)
        planner.graph = parts.graph
        return planner


#: The workspace key of a thread's prepared polygon, there once the thread has everything a
#: route needs (:meth:`Planner._prepare_thread`).
_READY = ("geometry", "exact", "ready")


def load(path, *, prepare: bool = True) -> Planner:
    """Read a model written by :meth:`Planner.save` (any version that
    :data:`divroute.schema.MODEL_VERSIONS` lists; older ones are migrated).

    With ``prepare`` (the default) the planner comes back ready to route: what the first
    route of the mesh walk, descent and the routing graph would otherwise build is built
    here (:meth:`Planner.prepare`), so that route is as fast as the next one.  Reading and
    preparing take about 0.5 s at k = 200k in a fresh process, most of it numba setting
    itself up, which a second thread's reading of the file overlaps.  ``prepare=False``
    leaves all of it to first use (the command line's ``inspect``, and ``route``, which
    prepares only its method and reports that apart).

    Raises
    ------
    ModelFileError
        Missing, empty, truncated, corrupt or foreign files, another version, or a custom
        divergence whose function cannot be imported.
    ParameterError
        A path that is not a str or os.PathLike.
    """
    prepare = check_bool(prepare, "prepare")
    if not prepare:
        from . import schema

        return Planner._from_parts(schema.read_model(path))
    import contextlib
    import threading

    # What the second thread's work imports (the catchment's module with a graph), imported
    # here: an import makes many small file system calls, each of which releases the GIL,
    # and a thread that takes it back that often beside one that holds it waits up to the
    # 5 ms switch interval each time (measured: load 0.52 s, against 0.59 s with the
    # imports on the second thread).
    from . import descent, graphroute, schema  # noqa: F401
    from ._jit import light_blas_check
    from .mesh import load_kernels
    from .methods.walks import prepare_walk

    # Strategy: numba's first load of compiled code sets numba itself up (about 0.3 s, most
    # of it Python holding the GIL), while reading the file is a few long calls that release
    # it (the read, the CRCs), and so is making the walk's transform (numpy).  So a second
    # thread reads the file, makes the planner and its transform, then the topology (whose
    # kernel waits for numba's compiler lock), while this thread loads the compiled kernels;
    # then planner.prepare() makes the rest, finding those made or being made.
    out: list = []
    made = threading.Event()

    def read():
        try:
            out.append(Planner._from_parts(schema.read_model(path)))
        except BaseException as exc:  # noqa: BLE001 - raised again on this thread
            out.append(exc)
            return
        finally:
            made.set()
        planner = out[0]
        # Failures here happen again in prepare(), which reports them.
        with contextlib.suppress(Exception):
            if planner._divergence.transform is not None:
                prepare_walk(planner, planner._divergence)
            planner.mesh.topology  # noqa: B018 - cached on first use

    reader = threading.Thread(target=read, name="divroute-load", daemon=True)
    reader.start()
    try:
        with light_blas_check():
            load_kernels()
        made.wait()
        if isinstance(out[0], BaseException):
            raise out[0]
        planner = out[0]
        prepare_read(planner, path)
    finally:
        reader.join()
    return planner


def prepare_read(planner: Planner, path, methods=("mesh", "descent", "graph")) -> float:
    """:meth:`Planner.prepare` of a planner just read from ``path``: its arrays passed the
    file's checks, so what fails while they are put to use (inconsistent shapes, loops no
    triangulation takes) is a corrupt file too, a ModelFileError that names it."""
    try:
        return planner.prepare(methods)
    except (DivrouteError, ArithmeticError, IndexError, KeyError, TypeError,
            ValueError) as exc:
        raise ModelFileError(f"{path}: corrupt model ({type(exc).__name__} while "
                             f"preparing it: {exc})") from exc


__all__ = ["build", "load", "Planner", "OutsideDomainError"]
