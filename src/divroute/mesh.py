"""Constrained Delaunay quality triangulation of a domain, and vectorised point location."""

from __future__ import annotations

import math
import threading
import weakref
from dataclasses import dataclass, field, fields
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._jit import HAVE_NUMBA, njit
from ._validate import as_points, point_text
from .errors import InvalidDomainError, OutsideDomainError, ParameterError
from .locate import _SORTED_BATCH, Locator, _find_one
from .topology import Topology

if TYPE_CHECKING:
    import scipy.sparse as sp

MIN_VERTICES = 100
MAX_VERTICES = 5_000_000
# Triangle's quality meshes hold about this many vertices per unit of area / max_area.
_VERTICES_PER_AREA_UNIT = 0.78
# Rounds of passage vertices (see `triangulate`, Notes): on a 256 x 256 grid with 20 % of its
# cells blocked (k = 200k) the chords left after each round were 2,958, 447, then 142; on
# the 512 x 512 one the interior vertices formed 151 components after one round, 1 after
# three (each round one run of Triangle: 1.4 s at k = 445k, of 14.6 s of meshing).
_PASSAGE_ROUNDS = 3
# Input vertices closer than this fraction of the mesh spacing to a straight line are dropped.
SIMPLIFY_FRACTION = 0.01
# A guard vertex sits this fraction of the mesh spacing before each partition point (box
# basis): the FEM boundary data then jumps within 0.05 h of t_j, not across a whole edge;
# measured on the disk at k = 50k this cuts the error of eq. (8) from 1.1e-2 to 8.7e-4.
GUARD_FRACTION = 0.05


def format_area(a: float) -> str:
    """Triangle's ``a`` switch takes a plain decimal; '1e-05' would read as switch 'e'."""
    return np.format_float_positional(float(a), precision=12, unique=False, trim="-")


@dataclass(frozen=True)
class BoundaryLoops:
    """Closed polylines that are meshed exactly, each with its arclength parameter.

    Attributes
    ----------
    loops : list of (p_i, 2) float arrays, loop 0 the outer ring (counter-clockwise),
        then the holes (clockwise); no closing repeat.
    """

    loops: tuple[NDArray[np.float64], ...]

    @cached_property
    def lengths(self) -> NDArray[np.float64]:
        if not HAVE_NUMBA or not self.loops:
            return np.array([_ring_cumlength(L)[-1] for L in self.loops])
        sizes = np.array([len(L) for L in self.loops])
        P = np.ascontiguousarray(np.concatenate(self.loops), dtype=np.float64)
        return _ring_totals(P, np.concatenate([[0], np.cumsum(sizes)]))

    def cumlength(self, i: int) -> NDArray[np.float64]:
        """Arclength at each vertex of loop i, and the total as a last entry."""
        return _ring_cumlength(self.loops[i])


def _ring_cumlength(P: NDArray[np.float64]) -> NDArray[np.float64]:
    seg = np.linalg.norm(np.roll(P, -1, axis=0) - P, axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


@njit
def _ring_cum(P, a, n):
    """``_ring_cumlength(P[a:a + n])``, the same operations in the same order (sequential
    sums as np.cumsum, ``sqrt(dx*dx + dy*dy)`` as the row norm)."""
    cum = np.empty(n + 1)
    cum[0] = 0.0
    acc = 0.0
    for i in range(n):
        j = a + i + 1 if i + 1 < n else a
        dx = P[j, 0] - P[a + i, 0]
        dy = P[j, 1] - P[a + i, 1]
        acc += math.sqrt(dx * dx + dy * dy)
        cum[i + 1] = acc
    return cum


@njit
def _ring_totals(P, starts):
    """``_ring_cumlength(P[starts[i]:starts[i + 1]])[-1]`` of every ring (18,719 rings of a
    cluttered grid took 2.3 s a loop at a time)."""
    out = np.empty(len(starts) - 1)
    for r in range(len(starts) - 1):
        out[r] = _ring_cum(P, starts[r], starts[r + 1] - starts[r])[-1]
    return out


def point_at_arclength(P: NDArray[np.float64], s: ArrayLike) -> NDArray[np.float64]:
    """Points at arclength positions ``s`` along the closed polyline P (start at P[0])."""
    cum = _ring_cumlength(P)
    s = np.mod(np.asarray(s, dtype=np.float64), cum[-1])
    e = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(P) - 1)
    a, b = P[e], P[(e + 1) % len(P)]
    t = (s - cum[e]) / np.maximum(cum[e + 1] - cum[e], np.finfo(float).tiny)
    return a + t[:, None] * (b - a)


def mesh_spacing(area: float, vertices: int) -> float:
    """Edge length of the equilateral triangles of a quality mesh with this many vertices."""
    max_area = _VERTICES_PER_AREA_UNIT * area / vertices
    return float(np.sqrt(4.0 * max_area / np.sqrt(3.0)))


def simplified_loops(domain, spacing: float) -> BoundaryLoops:
    """The domain's rings with nearly collinear vertices removed.

    Vertices that lie within ``SIMPLIFY_FRACTION * spacing`` of the line through their
    neighbours are invisible at the mesh's resolution but would force tiny triangles; they are
    dropped by a topology-preserving Douglas-Peucker simplification (shapely), so holes never
    touch the outer ring or each other, and then put back where the simplified free space
    would cover them (:func:`divroute.simplify.restore_covered`): the meshed domain lies
    within the domain.
    The rings keep their orientation and start vertex.
    """
    import shapely

    from .domain import oriented_rings
    from .simplify import restore_covered, ring_arrays

    refs = [np.asarray(L, dtype=np.float64) for L in domain.loops]

    def exact():
        return BoundaryLoops(tuple(np.ascontiguousarray(L) for L in refs))

    def oriented(rings):
        return oriented_rings(np.concatenate(rings), np.array([len(L) for L in rings]))

    poly = domain.to_shapely()
    simple = shapely.simplify(poly, SIMPLIFY_FRACTION * spacing, preserve_topology=True)
    if simple.geom_type != "Polygon" or simple.is_empty or not simple.is_valid:
        return exact()
    rings = ring_arrays(simple)  # the exterior, then the interiors in order
    if len(rings) != len(refs):
        return exact()
    # The simplification keeps a subset of each ring's vertices, so oriented as the domain's
    # loops (outer counter-clockwise, holes clockwise, each from its smallest vertex) a ring
    # starts at its loop's start vertex where that survived.
    loops = oriented(rings)
    if sum(map(len, loops)) == sum(map(len, refs)):
        return BoundaryLoops(tuple(loops))
    kept = restore_covered(refs, loops)
    if kept is None:
        return exact()
    return BoundaryLoops(tuple(oriented(kept)))


class cached_per_mesh:  # noqa: N801 - a decorator, named like functools.cached_property
    """:func:`functools.cached_property` with one lock per instance.

    Python 3.11's holds one lock per property for all instances, so a thread deriving one
    mesh's topology made every other thread wait for any other mesh's (the navmesh's, which
    a graph route needs while :meth:`divroute.planner.Planner.prepare` derives the dense
    mesh's on a second thread); 3.12's holds none, so two threads may both derive it.
    Here concurrent first uses of one mesh's property wait for one derivation, and other
    meshes' do not wait."""

    def __init__(self, func) -> None:
        self.func = func
        self.attrname = func.__name__
        self.__doc__ = func.__doc__
        self._locks: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self._guard = threading.Lock()

    def __set_name__(self, owner, name: str) -> None:
        self.attrname = name

    def __get__(self, instance, owner=None):
        if instance is None:
            return self
        cache = instance.__dict__
        try:
            return cache[self.attrname]
        except KeyError:
            pass
        with self._guard:
            lock = self._locks.setdefault(instance, threading.RLock())
        with lock:
            try:
                return cache[self.attrname]
            except KeyError:
                value = cache[self.attrname] = self.func(instance)
                return value


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh of a planar domain with its boundary loops in order.

    Attributes
    ----------
    vertices : (k, 2) float64
    triangles : (t, 3) int64, counter-clockwise
    loop_vertices : tuple of int arrays, the boundary vertices of each loop in arclength order
        (loop 0 is the outer ring)
    loop_arclength : tuple of float arrays, the arclength position of each of those vertices
        along its loop (measured from the loop's start vertex)
    loops : BoundaryLoops, the polylines that were meshed
    """

    vertices: NDArray[np.float64]
    triangles: NDArray[np.int64]
    loop_vertices: tuple[NDArray[np.int64], ...]
    loop_arclength: tuple[NDArray[np.float64], ...]
    loops: BoundaryLoops
    info: dict = field(default_factory=dict)

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    def __getstate__(self) -> dict:
        """The mesh without its caches (topology, point locator, trees): rebuilt on demand,
        so it pickles small."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @cached_per_mesh
    def boundary(self) -> NDArray[np.int64]:
        """Sorted indices of all boundary vertices."""
        return np.sort(np.concatenate(self.loop_vertices))

    @cached_per_mesh
    def is_boundary(self) -> NDArray[np.bool_]:
        mask = np.zeros(self.n_vertices, dtype=bool)
        mask[self.boundary] = True
        return mask

    @cached_per_mesh
    def topology(self) -> Topology:
        """Edges, vertex graph, boundary edges, triangle neighbours, vertex-to-triangle lists
        and link order, derived once (:class:`divroute.topology.Topology`)."""
        return Topology.from_triangles(self.vertices, self.triangles)

    @property
    def edges(self) -> NDArray[np.int64]:
        """(e, 2) unique undirected edges, smaller index first, in lexicographic order."""
        return self.topology.edges

    @cached_per_mesh
    def adjacency(self) -> sp.csr_matrix:
        """(k, k) symmetric CSR matrix of Euclidean edge lengths (the mesh graph), sharing
        the topology's arrays."""
        import scipy.sparse as sp

        T = self.topology
        k = self.n_vertices
        return sp.csr_matrix((T.lengths, T.indices, T.indptr), shape=(k, k))

    @cached_per_mesh
    def tolerance(self) -> float:
        """Rounding tolerance of the mesh's geometric predicates (the segment walk): 1e-9 of
        the bounding box's diagonal, and at least a few ulps of the coordinates (a domain
        far from the origin)."""
        V = self.vertices
        diagonal = float(np.hypot(*(V.max(axis=0) - V.min(axis=0))))
        return max(1e-9 * diagonal, 16 * np.finfo(np.float64).eps * float(np.abs(V).max()))

    @cached_per_mesh
    def barycentric_gradients(self) -> NDArray[np.float64]:
        """(t, 3, 2) the constant gradient of each corner's barycentric coordinate in each
        triangle (``grad lambda_i``: the edge opposite corner i turned inwards, over twice
        the area); compiled, bit for bit :func:`barycentric_gradients_plain` (9 ms at
        k = 200k, where the numpy formula and its temporaries took 80-170 ms)."""
        V = np.ascontiguousarray(self.vertices, dtype=np.float64)
        F = np.ascontiguousarray(self.triangles, dtype=np.int64)
        G = np.empty((len(F), 3, 2))  # numpy's allocation: huge pages (see topology.py)
        _barycentric_gradients(V, F, G)
        return G

    @cached_per_mesh
    def triangle_areas(self) -> NDArray[np.float64]:
        P = self.vertices[self.triangles]
        a, b = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]
        return 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])

    @cached_per_mesh
    def locator(self) -> Locator:
        """The point locator of the triangles grown by :attr:`tolerance`
        (:class:`divroute.locate.Locator`: a uniform grid of triangle lists; the lowest-
        numbered triangle holding a point exactly, else the lowest-numbered one holding it
        within the tolerance), built on first use in about 35 ms at k = 200k; read-only, so
        threads share it; left behind when the mesh is pickled."""
        return Locator.from_triangles(self.vertices, self.triangles, self.tolerance)

    @cached_per_mesh
    def _boundary_edges(self):
        """Boundary edges (each in one triangle): their STRtree, vertex pairs and triangles."""
        import shapely

        T = self.topology
        lines = shapely.linestrings(self.vertices[T.boundary_edges])
        return shapely.STRtree(lines), T.boundary_edges, T.boundary_owner

    @cached_per_mesh
    def snap_distance(self) -> float:
        """How far outside its boundary a point may be and still be located: 5 % of the median
        boundary edge, and at least twice the 1 % of the spacing by which the meshed boundary
        may depart from the domain's (``SIMPLIFY_FRACTION``): where a narrow slit of the
        domain became a sliver of tiny triangles, the median edge collapsed (a QA sweep: to
        2.9e-7 at a spacing of 0.0186), and points in the slit were 'outside'."""
        E = self.topology.boundary_edges
        lengths = np.linalg.norm(self.vertices[E[:, 0]] - self.vertices[E[:, 1]], axis=1)
        floor = 2.0 * SIMPLIFY_FRACTION * float(self.info.get("spacing", 0.0))
        return max(0.05 * float(np.median(lengths)), floor)

    def locate(self, points: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Containing triangle and barycentric weights of many points at once.

        A point outside the mesh but within :attr:`snap_distance` of its boundary (in the
        domain, in the thin sliver that the meshed boundary cuts off where it simplifies the
        domain's) is located at its nearest point on the boundary.

        Parameters
        ----------
        points : (N, 2) array_like

        Returns
        -------
        tri : (N,) int64, the index of the containing triangle
        bary : (N, 3) float64, weights of that triangle's vertices (non-negative, sum 1)

        Raises
        ------
        OutsideDomainError
            If any point is farther outside the mesh; the message names the first one.
        """
        P = _as_points(points)
        tri, Q = self.find_triangles(P, self.snap_distance)
        far = np.flatnonzero(tri < 0)
        if len(far):
            x, y = P[far[0]]
            more = f" (and {len(far) - 1} more)" if len(far) > 1 else ""
            raise OutsideDomainError(f"point {point_text(x, y)} is outside the domain{more}")
        bary = self.barycentric(Q, tri)
        return tri, bary

    def locate_checked(self, P: NDArray[np.float64], *, sliver: bool = False):
        """:meth:`locate` of a contiguous (N, 2) float64 array of finite points (a route's
        checked start and goal), with the same results and none of the argument checks:
        a few microseconds where every point lies in a triangle.  With ``sliver``, also
        which points lie in no triangle (in the domain's thin sliver outside the meshed
        boundary, located by :meth:`locate`'s snap): (tri, weights, outside)."""
        if len(P) < _SORTED_BATCH:  # a route's two ends: one compiled call
            tri, W, found = _find_weighted(*self.locator.kernel_args, P)
        else:
            tri = self.locator.find(P)
            found = bool((tri >= 0).all())
            W = _clipped_weights(self.vertices, self.triangles, tri, P) if found else None
        if not found:
            outside = tri < 0
            tri, W = self.locate(P)
        else:
            outside = np.zeros(len(P), dtype=bool)
        return (tri, W, outside) if sliver else (tri, W)

    def find_triangles(self, points: ArrayLike, snap: float
                       ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Containing triangles of points (N, 2), without raising.

        A point in a triangle grown by :attr:`tolerance` gets the triangle :attr:`locator`
        names (the lowest-numbered one holding it exactly, else the lowest-numbered one
        holding it within the tolerance: a point on an edge or vertex gets the
        lowest-numbered triangle around it that its rounded distances put it in) and stays
        where it is; a point outside them but within ``snap`` of the boundary gets the
        triangle of its nearest boundary edge and is moved onto that edge; a point farther
        out gets -1.

        Returns
        -------
        tri : (N,) int64
        moved : (N, 2) float64, the points, those snapped moved onto the boundary
        """
        P = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        tri = self.locator.find(P)
        bad = np.flatnonzero(tri < 0)
        Q = P
        if len(bad):
            import shapely

            tree, E, owner = self._boundary_edges
            near, dist = tree.query_nearest(shapely.points(P[bad]), return_distance=True,
                                            all_matches=False)
            close = dist <= snap
            bad, e = bad[near[0][close]], near[1][close]
            a, b = self.vertices[E[e, 0]], self.vertices[E[e, 1]]
            d = b - a
            t = np.clip(np.einsum("ij,ij->i", P[bad] - a, d) / np.einsum("ij,ij->i", d, d),
                        0.0, 1.0)
            Q = P.copy()
            Q[bad] = a + t[:, None] * d
            tri[bad] = owner[e]
        return tri, Q

    def barycentric(self, points: ArrayLike, tri: ArrayLike) -> NDArray[np.float64]:
        """Barycentric weights of ``points`` in the triangles ``tri`` (clipped to >= 0 and
        renormalised: a point rounded just outside its triangle gets weights on its edge)."""
        P = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        t = np.ascontiguousarray(tri, dtype=np.int64).reshape(-1)
        if len(t) != len(P) or len(t) and (t.min() < 0 or t.max() >= len(self.triangles)):
            raise ParameterError(f"barycentric: {len(P)} points need as many triangle "
                                 f"indices in 0..{len(self.triangles) - 1}")
        return _clipped_weights(self.vertices, self.triangles, t, P)

    def onto_triangle(self, tri: int, point: ArrayLike) -> NDArray[np.float64]:
        """``point`` itself when it lies in triangle ``tri``, else the point of the triangle
        its clipped barycentric weights give: where :meth:`locate` put a point of the
        domain's thin sliver outside the meshed boundary.  Segment tests on the mesh start
        there (the step from the point to it stays within the snap distance, in the
        domain)."""
        p = np.asarray(point, dtype=np.float64)
        T = self.vertices[self.triangles[tri]]
        w = barycentric_point(T, p)
        if w.min() >= 0.0:
            return p
        w = np.clip(w, 0.0, None)
        return (w / w.sum()) @ T

    def nearest_interior_corner(self, tri: ArrayLike, weights: ArrayLike) -> NDArray[np.int64]:
        """For points given by triangles ``tri`` (N,) and barycentric weights (N, 3): the
        nearest (Euclidean) corner of each triangle that is not on the boundary, or the
        nearest corner when all three are (a triangle in a corner or a narrow corridor).

        The mesh vertex that carries a point's geodesics and potentials (site graphs, the
        entry legs of graph routes, the harmonic baseline's target)."""
        tri = np.atleast_1d(np.asarray(tri, dtype=np.int64))
        W = np.asarray(weights, dtype=np.float64).reshape(-1, 3)
        C = self.triangles[tri]
        T = self.vertices[C]
        P = np.einsum("ij,ijk->ik", W, T)
        d = np.linalg.norm(T - P[:, None, :], axis=2)
        on_b = self.is_boundary[C]
        d = np.where(on_b & ~on_b.all(axis=1, keepdims=True), np.inf, d)
        return C[np.arange(len(C)), np.argmin(d, axis=1)]

    def interior_corners(self, tri: int, *, ring: bool = False) -> NDArray[np.int64]:
        """The interior (non-boundary) corners of triangle ``tri``; with ``ring``, the interior
        vertices among its corners and their neighbours.  Widened where there are none:
        corners -> ring -> the corners themselves (in a corridor about one triangle wide every
        vertex near a point may be on the boundary, and a walk needs somewhere to start and
        end)."""
        C = self.triangles[tri]
        if not ring:
            inner = C[~self.is_boundary[C]]
            if len(inner):
                return inner
        T = self.topology
        around = np.unique(np.concatenate([C] + [T.neighbours(v) for v in C]))
        inner = around[~self.is_boundary[around]]
        return inner if len(inner) else C.astype(np.int64)

    def min_angle(self, *, exclude_input_corners: bool = True) -> float:
        """Smallest triangle angle in degrees (optionally ignoring angles at sharp input
        corners, which no triangulation can raise)."""
        sharp = self.info.get("sharp_corners") if exclude_input_corners else None
        return _min_angle(self.vertices, self.triangles, sharp)

    def __repr__(self) -> str:
        return (
            f"Mesh(vertices={self.n_vertices}, triangles={len(self.triangles)}, "
            f"boundary_vertices={len(self.boundary)}, loops={len(self.loop_vertices)})"
        )


def barycentric(T: ArrayLike, points: ArrayLike) -> NDArray[np.float64]:
    """Barycentric weights (..., 3) of points (..., 2) in triangles T (..., 3, 2), unclipped
    (negative outside).  :func:`barycentric_point` is the same formula for one point."""
    T = np.asarray(T, dtype=np.float64)
    P = np.asarray(points, dtype=np.float64)
    a, b, c = T[..., 0, :], T[..., 1, :], T[..., 2, :]
    det = (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (c[..., 0] - a[..., 0]) * (
        b[..., 1] - a[..., 1])
    l1 = ((P[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1])
          - (c[..., 0] - a[..., 0]) * (P[..., 1] - a[..., 1])) / det
    l2 = ((b[..., 0] - a[..., 0]) * (P[..., 1] - a[..., 1])
          - (P[..., 0] - a[..., 0]) * (b[..., 1] - a[..., 1])) / det
    return np.stack([1.0 - l1 - l2, l1, l2], axis=-1)


def load_kernels() -> None:
    """Load from numba's cache the compiled kernels that a mesh's topology, point locator,
    point location and barycentric gradients run (on a one-triangle mesh, with arguments of
    the types a mesh gives them).

    The first compiled call of a process also sets numba itself up (about 0.3 s, mostly
    Python holding the GIL): :func:`divroute.load` calls this while another thread reads
    the file."""
    V = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    F = np.array([[0, 1, 2]], dtype=np.int64)
    Topology.from_triangles(V, F)
    locator = Locator.from_triangles(V, F, 0.0)
    locator.find(np.full((1, 2), 0.25))
    locator.triangle_at(0.25, 0.25)
    _clipped_weights(V, F, np.zeros(1, np.int64), np.full((1, 2), 0.25))
    _barycentric_gradients(V, F, np.empty((1, 3, 2)))


def barycentric_gradients_plain(V: ArrayLike, F: ArrayLike) -> NDArray[np.float64]:
    """:attr:`Mesh.barycentric_gradients` in numpy: the reference of the compiled kernel."""
    P = np.asarray(V, dtype=np.float64)[np.asarray(F)]
    area2 = ((P[:, 1, 0] - P[:, 0, 0]) * (P[:, 2, 1] - P[:, 0, 1])
             - (P[:, 2, 0] - P[:, 0, 0]) * (P[:, 1, 1] - P[:, 0, 1]))
    G = np.empty((len(P), 3, 2))
    for i in range(3):
        e = P[:, (i + 2) % 3] - P[:, (i + 1) % 3]
        G[:, i, 0] = -e[:, 1] / area2
        G[:, i, 1] = e[:, 0] / area2
    return G


@njit
def _barycentric_gradients(V, F, G):
    """:func:`barycentric_gradients_plain` into G (t, 3, 2): the same operations in the same
    order (no fastmath), so bit for bit."""
    for j in range(F.shape[0]):
        ax, ay = V[F[j, 0], 0], V[F[j, 0], 1]
        bx, by = V[F[j, 1], 0], V[F[j, 1], 1]
        cx, cy = V[F[j, 2], 0], V[F[j, 2], 1]
        area2 = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
        # Corner i's opposite edge runs from corner i + 1 to corner i + 2.
        G[j, 0, 0] = -(cy - by) / area2
        G[j, 0, 1] = (cx - bx) / area2
        G[j, 1, 0] = -(ay - cy) / area2
        G[j, 1, 1] = (ax - cx) / area2
        G[j, 2, 0] = -(by - ay) / area2
        G[j, 2, 1] = (bx - ax) / area2


@njit
def _clipped_weights(V, F, tri, P):
    """:func:`barycentric` of P[i] in triangle tri[i], clipped to >= 0 and renormalised:
    the same operations in the same order as the numpy formula, so bit for bit."""
    W = np.empty((len(P), 3))
    for i in range(len(P)):
        a, b, c = F[tri[i], 0], F[tri[i], 1], F[tri[i], 2]
        ax, ay = V[a, 0], V[a, 1]
        bx, by = V[b, 0], V[b, 1]
        cx, cy = V[c, 0], V[c, 1]
        px, py = P[i, 0], P[i, 1]
        det = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
        l1 = ((px - ax) * (cy - ay) - (cx - ax) * (py - ay)) / det
        l2 = ((bx - ax) * (py - ay) - (px - ax) * (by - ay)) / det
        w0 = max(1.0 - l1 - l2, 0.0)
        w1 = max(l1, 0.0)
        w2 = max(l2, 0.0)
        s = w0 + w1 + w2
        W[i, 0] = w0 / s
        W[i, 1] = w1 / s
        W[i, 2] = w2 / s
    return W


@njit
def _find_weighted(V, F, x0, y0, inv_h, nx, ny, ptr, tri, tol, P):
    """The locator's triangle of each point of P (:func:`divroute.locate._find_one`) and,
    where every point has one, their :func:`_clipped_weights`, in one call: (tri, W, all
    found); W is left empty when a point has none."""
    out = np.empty(len(P), np.int64)
    found = True
    for i in range(len(P)):
        out[i] = _find_one(V, F, x0, y0, inv_h, nx, ny, ptr, tri, P[i, 0], P[i, 1], tol)
        found = found and out[i] >= 0
    if not found:
        return out, np.zeros((0, 3)), False
    return out, _clipped_weights(V, F, out, P), True


def barycentric_point(T: ArrayLike, z: ArrayLike) -> NDArray[np.float64]:
    """:func:`barycentric` of one point z (2,) in one triangle T (3, 2), in Python floats:
    the descent evaluates it at every move, where numpy's per-call overhead would dominate
    (3 us against 1 us).  The same operations in the same order, so bit-identical."""
    (ax, ay), (bx, by), (cx, cy) = np.asarray(T, dtype=np.float64).tolist()
    zx, zy = float(z[0]), float(z[1])
    det = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
    l1 = ((zx - ax) * (cy - ay) - (cx - ax) * (zy - ay)) / det
    l2 = ((bx - ax) * (zy - ay) - (zx - ax) * (by - ay)) / det
    return np.array([1.0 - l1 - l2, l1, l2])


def _as_points(points: ArrayLike) -> NDArray[np.float64]:
    """(N, 2) finite float64 points (:func:`divroute._validate.as_points`), one (x, y) pair
    as (1, 2)."""
    P, _ = as_points(points)
    if not np.all(np.isfinite(P)):
        i = int(np.flatnonzero(~np.all(np.isfinite(P), axis=1))[0])
        raise OutsideDomainError(f"point {i} ({P[i, 0]}, {P[i, 1]}) is not finite")
    return P


def _resample_loop(
    P: NDArray[np.float64], spacing: float, marks: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Split the edges of closed polyline P so none is longer than ``spacing``, and insert
    points at the arclength positions ``marks``; return points and their arclength."""
    cum = _ring_cumlength(P)
    total = cum[-1]
    s = [cum[:-1]]
    seglen = np.diff(cum)
    nsub = np.maximum(1, np.ceil(seglen / spacing - 1e-9).astype(int))
    for e in np.flatnonzero(nsub > 1):
        s.append(cum[e] + seglen[e] * np.arange(1, nsub[e]) / nsub[e])
    s = np.sort(np.concatenate(s))
    if len(marks):
        marks = np.mod(np.asarray(marks, dtype=np.float64), total)
        # Drop resampled points too close to a mark (not input corners) so no sliver appears.
        near = _nearest_mark(s, marks, total)
        corner = np.isin(s, cum[:-1])
        s = s[(near > 0.3 * spacing) | corner]
        s = np.unique(np.concatenate([s, marks]))
    s = _dedupe_sorted(s, total, _dedupe_gap(total, float(np.abs(P).max())))
    return point_at_arclength(P, s), s


def _resample_loops(loops, spacing: float, marks) -> tuple[list, list]:
    """:func:`_resample_loop` of every loop: (points, arclengths), each a list by loop.

    Strategy: all loops go through :func:`_resample_rings` in one compiled call, bit for
    bit the same arithmetic (tested): 0.3-1 ms of numpy calls a loop made the resampling of
    a 512 x 512 grid with 20 % of its cells blocked (18,719 loops, each with a partition
    point) take 10-19 s.  Without numba, the plain function loop by loop."""
    if not HAVE_NUMBA:
        out = [_resample_loop(P, spacing, m) for P, m in zip(loops, marks)]
        return [q for q, _ in out], [a for _, a in out]
    sizes = np.array([len(L) for L in loops])
    starts = np.concatenate([[0], np.cumsum(sizes)])
    P = np.ascontiguousarray(np.concatenate(loops), dtype=np.float64)
    M = [np.asarray(m, dtype=np.float64).ravel() for m in marks]
    mstarts = np.concatenate([[0], np.cumsum([len(m) for m in M])])
    Mc = np.ascontiguousarray(np.concatenate(M) if len(M) else np.zeros(0))
    Qc, sc, counts = _resample_rings(P, starts, float(spacing), Mc, mstarts)
    cuts = np.cumsum(counts)[:-1]
    return list(np.split(Qc, cuts)), list(np.split(sc, cuts))


@njit
def _resample_rings(P, starts, spacing, M, mstarts):
    """:func:`_resample_loop` of each ring ``P[starts[i]:starts[i + 1]]`` with the marks
    ``M[mstarts[i]:mstarts[i + 1]]``: (points, arclengths, count by ring), the same
    floating-point operations in the same order (:func:`_ring_cum`, numpy's float
    modulo)."""
    m = len(starts) - 1
    Qs = [np.empty((0, 2))]
    Ss = [np.empty(0)]
    Qs.pop()
    Ss.pop()
    counts = np.zeros(m, np.int64)
    tiny = np.finfo(np.float64).tiny
    for r in range(m):
        a, n = starts[r], starts[r + 1] - starts[r]
        cum = _ring_cum(P, a, n)
        total = cum[n]
        nsub = np.empty(n, np.int64)
        size = 0
        for e in range(n):
            nsub[e] = max(1, int(math.ceil((cum[e + 1] - cum[e]) / spacing - 1e-9)))
            size += nsub[e]
        s = np.empty(size)
        k = 0
        for e in range(n):
            s[k] = cum[e]
            k += 1
        for e in range(n):
            seglen = cum[e + 1] - cum[e]
            for i in range(1, nsub[e]):
                s[k] = cum[e] + seglen * i / nsub[e]
                k += 1
        s = np.sort(s)
        if mstarts[r + 1] > mstarts[r]:
            marks = np.mod(M[mstarts[r]:mstarts[r + 1]], total)
            # the resampled points farther than 0.3 spacing from every mark, and corners
            order = np.sort(marks)
            at = np.searchsorted(order, s)
            near = np.full(len(s), np.inf)
            for o in range(-_MARK_WINDOW, _MARK_WINDOW):
                d = np.mod(s - order[np.mod(at + o, len(order))], total)
                d = np.abs(np.where(d > total / 2, d - total, d))
                near = np.minimum(near, d)
            corners = cum[:-1]
            at = np.minimum(np.searchsorted(corners, s), n - 1)
            keep = (near > 0.3 * spacing) | (corners[at] == s)
            s = np.unique(np.concatenate((s[keep], marks)))
            size = len(s)
        # _dedupe_sorted
        big = 0.0
        for i in range(a, a + n):
            big = max(big, abs(P[i, 0]), abs(P[i, 1]))
        eps = _dedupe_gap(total, big)
        keep = np.ones(size, np.bool_)
        for i in range(1, size):
            keep[i] = s[i] - s[i - 1] > eps
        s = s[keep]
        if len(s) > 1 and total - s[-1] + s[0] <= eps:
            s = s[:-1]
        # point_at_arclength
        u = np.mod(s, total)
        e_at = np.searchsorted(cum, u, side="right") - 1
        Q = np.empty((len(s), 2))
        for i in range(len(s)):
            e = min(max(e_at[i], 0), n - 1)
            b = a + (e + 1) % n
            t = (u[i] - cum[e]) / max(cum[e + 1] - cum[e], tiny)
            for c in range(2):
                Q[i, c] = P[a + e, c] + t * (P[b, c] - P[a + e, c])
        Qs.append(Q)
        Ss.append(s)
        counts[r] = len(s)
    N = int(counts.sum())
    Qc = np.empty((N, 2))
    Sc = np.empty(N)
    k = 0
    for r in range(m):
        c = counts[r]
        Qc[k:k + c] = Qs[r]
        Sc[k:k + c] = Ss[r]
        k += c
    return Qc, Sc, counts


#: Marks on each side of a point, in sorted order, that :func:`_nearest_mark` compares.
_MARK_WINDOW = 2


def _nearest_mark(s, marks, period):
    """The cyclic distance from each position s to its nearest mark (all in [0, period]):
    ``min_j |_cyclic_diff(s, marks[j], period)|``, the same values.

    Strategy: on a circle the nearest mark is a neighbour of s in sorted order; the two on
    each side are compared (:data:`_MARK_WINDOW`; equal and nearly equal marks sit side by
    side), each with the formula of the whole comparison, so that a loop with many marks
    costs a few passes over s, not one per mark and not an (s, marks) array: 100 marks on
    a maze's outer ring of 625,000 resampled points took 8 s and would take 0.5 GB."""
    order = np.sort(marks)
    at = np.searchsorted(order, s)
    near = np.full(len(s), np.inf)
    for o in range(-_MARK_WINDOW, _MARK_WINDOW):
        near = np.minimum(near, np.abs(_cyclic_diff(s, order[np.mod(at + o, len(order))],
                                                    period)))
    return near


def _cyclic_diff(a, b, period):
    d = np.mod(a - b, period)
    return np.where(d > period / 2, d - period, d)


#: Boundary points closer than this many units of float64's rounding of the coordinates'
#: magnitude are one: far from the origin (UTM's 5e6 m, where float64 resolves 1e-9 m) two
#: points that a partition mark and a corner put nanometres apart rounded to one vertex, and
#: the Laplacian divided by a zero area.
MIN_GAP_ROUNDINGS = 64
#: float64's rounding unit (2.2e-16), as the kernels take it.
_EPS = float(np.finfo(np.float64).eps)


@njit
def _dedupe_gap(total, magnitude):
    """The arclength within which consecutive boundary points are merged: 1e-9 of the
    loop's length, and at least MIN_GAP_ROUNDINGS roundings of the coordinates' magnitude."""
    return max(1e-9 * total, MIN_GAP_ROUNDINGS * _EPS * magnitude)


def _dedupe_sorted(s, total, eps):
    keep = np.r_[True, np.diff(s) > eps]
    s = s[keep]
    if len(s) > 1 and total - s[-1] + s[0] <= eps:
        s = s[:-1]
    return s


#: A mesh that narrow gaps would make larger than this many times the vertices asked is
#: refused before Triangle runs (:func:`narrow_gap_estimate`), as is one beyond MAX_VERTICES.
NARROW_FACTOR = 100


def narrow_gap_estimate(V, nxt, ring, h):
    """Where the boundary comes closer to itself than the spacing ``h``: (estimated vertices
    that the quality refinement adds, the narrowest gap, the vertex at it, the vertex or
    segment start across it).

    A quality mesh (bounded angles) has triangles no larger than the local feature size, so
    a gap of width g between walls of length L takes about L / g triangles across it: here
    each boundary edge counts twice the integral of ds / g(s) along it beyond its length /
    h, g the distance across free space to a part of the boundary that is not its own
    neighbourhood (capped at h, known at the edge's ends and taken linear between them).
    Measured against
    Triangle (two holes g apart, sides of 0.6 in a unit square, target 5,000): g = 1e-5
    made 245k vertices, 1e-6 2.0M (estimates 240k and 2.4M); 1e-7 ran for over 4 minutes.

    Strategy: a k-d tree's pairs of vertices within h (the ring neighbours among them are
    skipped), then the distance from each vertex to the segments that start or end at its
    partner; all vectorised."""
    from scipy.spatial import cKDTree

    n = len(V)
    prv = np.empty(n, dtype=np.int64)
    prv[nxt] = np.arange(n)
    pairs = cKDTree(V).query_pairs(h, output_type="ndarray")
    if not len(pairs):
        return 0.0, h, -1, -1
    i = np.concatenate([pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    # Each partner's two segments: (j, nxt j) and (prv j, j), as start indices.
    i, seg = np.concatenate([i, i]), np.concatenate([j, prv[j]])
    # Not a segment of i's own neighbourhood (two vertices along its ring either way): at a
    # corner those come close without narrowing anything.
    near = np.zeros(len(i), dtype=bool)
    back, ahead = i.copy(), i.copy()
    for _ in range(3):
        near |= (seg == back) | (seg == ahead)
        back, ahead = prv[back], nxt[ahead]
    i, seg = i[~near], seg[~near]
    if not len(i):
        return 0.0, h, -1, -1
    A, B, P = V[seg], V[nxt[seg]], V[i]
    d = B - A
    # Across free space only: i on the free side of the segment (the left of a ring walked
    # with free space on its left; an obstacle's two faces are close across the obstacle,
    # where Triangle puts no vertex).
    area = np.zeros(ring.max() + 1)
    np.add.at(area, ring, V[:, 0] * V[nxt, 1] - V[nxt, 0] * V[:, 1])
    left = np.where(np.arange(len(area)) == 0, 1.0, -1.0) * np.sign(area)
    free = (d[:, 0] * (P[:, 1] - A[:, 1]) - d[:, 1] * (P[:, 0] - A[:, 0])) * left[ring[seg]] > 0
    if not free.any():
        return 0.0, h, -1, -1
    i, seg, A, d, P = i[free], seg[free], A[free], d[free], P[free]
    t = np.clip(np.einsum("ij,ij->i", P - A, d) / np.maximum(np.einsum("ij,ij->i", d, d),
                                                              1e-300), 0.0, 1.0)
    dist = np.hypot(*(P - A - t[:, None] * d).T)
    lfs = np.full(n, h)
    np.minimum.at(lfs, i, dist)
    # The triangles along an edge are about the integral of ds / width, the width taken
    # linear between its ends' (capped at h): a passage of length L and width g gives L / g
    # (each side), corners facing each other only a logarithm (the mesh grades away from
    # the point, as at a point contact that the domain's rule closed).
    a = np.maximum(lfs, 1e-300 * h)
    b = a[nxt]
    length = np.hypot(*(V[nxt] - V).T)
    with np.errstate(divide="ignore", invalid="ignore"):
        across = np.where(np.abs(b - a) > 1e-9 * np.maximum(a, b),
                          length * np.log(b / a) / (b - a), length / a)
    extra = 2.0 * float(np.sum(np.maximum(across - length / h, 0.0)))
    k = int(np.argmin(dist))
    return extra, float(dist[k]), int(i[k]), int(seg[k])


def _check_narrow_gaps(Vin, nxt, ring, h, vertices, centre, scale) -> None:
    """ResourceLimitError, naming the gap, where :func:`narrow_gap_estimate` says the mesh
    would exceed NARROW_FACTOR times the vertices asked or MAX_VERTICES."""
    extra, gap, a, b = narrow_gap_estimate(Vin, nxt, ring, h)
    estimate = vertices + extra
    limit = min(NARROW_FACTOR * vertices, MAX_VERTICES)
    # Refused where the gaps dominate: a mesh asked at MAX_VERTICES is not refused for the
    # few vertices its corners add.
    if estimate <= limit or extra <= vertices:
        return
    from .errors import ResourceLimitError

    def name(r):
        return "the outer ring" if r == 0 else f"hole {r - 1}"

    where = Vin[a] * scale + centre
    between = (f"between {name(ring[a])} and {name(ring[b])}" if ring[a] != ring[b]
               else f"within {name(ring[a])}")
    raise ResourceLimitError(
        f"the free space narrows to {gap * scale:.3g} at {point_text(*where)} ({between}), "
        f"{h / gap:,.0f} times below the mesh's spacing {h * scale:.3g}: a quality mesh "
        f"needs about {estimate:,.0f} vertices to resolve it (vertices={vertices:,} asked; "
        f"refused above {limit:,}). Widen or close the gap (or simplify the map), or ask "
        f"for more vertices")


def triangulate(
    domain,
    vertices: int = 200_000,
    *,
    min_angle: float = 25.0,
    loops: BoundaryLoops | None = None,
    marks: list[NDArray[np.float64]] | None = None,
    spacing: float | None = None,
    tolerance: float = 0.15,
    max_iterations: int = 4,
    progress=None,
) -> Mesh:
    """Constrained Delaunay quality triangulation with a target vertex count.

    Parameters
    ----------
    domain : Domain
    vertices : int
        Target number of mesh vertices k; reached within ``tolerance`` (default 15 %) by
        re-meshing with a corrected maximum triangle area.
    min_angle : float
        Minimum angle in degrees (Triangle's ``q`` switch); angles at input corners sharper
        than this stay as they are.
    loops : BoundaryLoops, optional
        The boundary polylines to mesh (default: :func:`simplified_loops` of the domain).
    marks : list of float arrays, optional
        For each loop, arclength positions that must become mesh vertices (the partition
        points of the boundary and their guards).
    spacing : float, optional
        Boundary edge length; default from the target count.

    Returns
    -------
    Mesh

    Notes
    -----
    Uses Shewchuk's Triangle (switches ``p q a D``: a conforming Delaunay quality mesh, so
    every cotangent weight is non-negative and the discrete maximum principle holds).

    **Passages.**  Where a passage is about one mesh spacing wide (the 1-cell gaps of a grid
    map at k comparable to its cell count), Triangle spans it with edges from wall to wall
    (:func:`passage_chords`) and puts no vertex inside.  The harmonic coordinates of a
    boundary vertex are its segment's indicator, so the distances are infinite there: the
    greedy walk and the descent, which move through interior vertices, could not cross such
    a passage, and the interior vertices fell apart into many components (770 on a 256 x 256
    grid with 30 % of its cells blocked, k = 194k).  Each such chord's midpoint is added as
    an input vertex and the domain meshed again (up to three rounds, counted in
    ``info["passage_vertices"]``).  Measured on that grid, 100 seeded pairs: taut mesh-walk
    length / exact optimum 1.357 -> 1.087 at the median, the walk's p95 time 84 -> 2.1 ms and
    the descent's 93 -> 12 ms (30 -> 2 fallbacks to the walk), for k = 206k.
    Coordinates are shifted and scaled to the unit box before meshing, so domains of any
    size and offset mesh alike.
    """
    import triangle as tr

    vertices = int(vertices)
    if vertices < MIN_VERTICES:
        raise ParameterError(f"vertices must be at least {MIN_VERTICES}, got {vertices}")
    if vertices > MAX_VERTICES:
        raise ParameterError(f"vertices must be at most {MAX_VERTICES:,}, got {vertices:,}")
    numeric = isinstance(min_angle, (int, float, np.integer, np.floating))
    if isinstance(min_angle, bool) or not (numeric and 0 < min_angle <= 33):
        raise ParameterError(f"min_angle must be in (0, 33] degrees, got {min_angle!r}")
    area = float(domain.area)
    if spacing is None:
        spacing = mesh_spacing(area, vertices)
    if loops is None:
        loops = simplified_loops(domain, spacing)
    if marks is None:
        marks = [np.zeros(0)] * len(loops.loops)

    # Strategy: normalise to the unit box so Triangle sees well-scaled numbers.
    allpts = np.concatenate(loops.loops)
    lo = allpts.min(axis=0)
    scale = float(np.max(allpts.max(axis=0) - lo))
    if not scale > 0 or not np.isfinite(scale):
        raise InvalidDomainError("the domain has zero extent")
    centre = lo

    Qs, arcs = _resample_loops(loops.loops, spacing, marks)
    sizes = np.array([len(Q) for Q in Qs])
    Vin = (np.concatenate(Qs) - centre) / scale
    arc_in = np.concatenate(arcs)
    loop_in = np.repeat(np.arange(len(Qs)), sizes)
    nin = len(Vin)
    # Segments: each vertex to the next of its loop, the last back to the loop's first.
    idx = np.arange(nin)
    ends = np.cumsum(sizes)
    nxt = idx + 1
    nxt[ends - 1] = ends - sizes
    Sin = np.stack([idx, nxt], axis=1)
    if nin > vertices:
        raise ParameterError(
            f"the boundary alone needs {nin:,} mesh vertices, more than vertices={vertices:,}; "
            "ask for more vertices or simplify the domain"
        )
    _check_narrow_gaps(Vin, nxt, loop_in, spacing / scale, vertices, centre, scale)
    holes = _hole_points(domain, loops, centre, scale)
    # Markers: input vertex i and its outgoing segment carry i + 2 (0 and 1 are Triangle's).
    markers = np.arange(nin) + 2
    A = {"vertices": Vin, "segments": Sin, "segment_markers": markers, "vertex_markers": markers}
    if len(holes):
        A["holes"] = holes

    max_area = _VERTICES_PER_AREA_UNIT * area / vertices / scale**2
    result = None
    sharp_in = _sharp_corners(Vin, Sin, min_angle)
    conforming = True
    for _ in range(max_iterations):
        # D: conforming Delaunay, so no angle opposite a boundary edge is obtuse and every
        # cotangent weight is non-negative (without it, ~1 % of boundary edges at k = 200k
        # came out negative on the office domain); same vertex count and speed.  In a few
        # meshes D leaves one triangle below the angle bound (20-23 degrees seen); those are
        # meshed again without D, and their negative weights are reported instead.
        flags = f"pq{min_angle:g}a{format_area(max_area)}{'D' if conforming else ''}Q"
        result = tr.triangulate(A, flags)
        if conforming and _min_angle(result["vertices"], result["triangles"],
                                     sharp_in) < min_angle - 1e-6:
            conforming = False
            flags = flags.replace("D", "")
            result = tr.triangulate(A, flags)
        got = len(result["vertices"])
        if abs(got - vertices) <= 0.5 * tolerance * vertices:
            break
        interior_target = max(vertices - nin, 1)
        interior_got = max(got - nin, 1)
        max_area *= interior_got / interior_target
        if progress is not None:
            progress(f"re-meshing: {got:,} vertices for a target of {vertices:,}")

    result, passage = _with_passages(tr, A, flags, result, np.zeros((0, 2)))
    if conforming and len(passage) and _min_angle(result["vertices"], result["triangles"],
                                                  sharp_in) < min_angle - 1e-6:
        # As in the loop above: without D, keeping the passage vertices found so far.
        conforming = False
        flags = flags.replace("D", "")
        result = tr.triangulate(_with_points(A, passage), flags)
        result, passage = _with_passages(tr, A, flags, result, passage)
    V = np.asarray(result["vertices"], dtype=np.float64) * scale + centre
    F = np.asarray(result["triangles"], dtype=np.int64)
    vm = np.asarray(result["vertex_markers"]).ravel().astype(np.int64)
    # Triangle gives a Steiner point on a segment that segment's marker; recover its arclength.
    on_boundary = vm >= 2
    bidx = np.flatnonzero(on_boundary)
    parent = vm[bidx] - 2
    base = Vin[parent] * scale + centre
    arc = arc_in[parent] + np.linalg.norm(V[bidx] - base, axis=1)
    loop = loop_in[parent]
    # Input vertices keep their exact positions.
    is_input = bidx < nin
    arc[is_input] = arc_in[bidx[is_input]]
    # Each loop's vertices by arclength, ties in index order (a stable sort by loop, then
    # arclength: one sort, where a scan per loop took 1-2 s for 12,000 loops).
    order = np.lexsort((arc, loop))
    cuts = np.cumsum(np.bincount(loop, minlength=len(loops.loops)))[:-1]
    loop_vertices = np.split(bidx[order], cuts)
    loop_arcs = np.split(arc[order], cuts)
    # Orient triangles counter-clockwise.
    P = V[F]
    d = (P[:, 1, 0] - P[:, 0, 0]) * (P[:, 2, 1] - P[:, 0, 1]) - (P[:, 2, 0] - P[:, 0, 0]) * (
        P[:, 1, 1] - P[:, 0, 1]
    )
    F[d < 0] = F[d < 0][:, [0, 2, 1]]
    _check_resolved(P, d)
    sharp = _sharp_corners(Vin * scale + centre, Sin, min_angle)
    # Renumber the vertices along a Hilbert curve: neighbours get nearby indices, so a walk
    # over the mesh touches memory in few cache lines (see _locality_order).
    perm = _locality_order(V)
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    V = V[perm]
    F = inv[F]
    loop_vertices = [inv[lv] for lv in loop_vertices]
    sharp = inv[sharp]
    info = {"conforming_delaunay": conforming,
        "target_vertices": vertices,
        "spacing": spacing,
        "max_area": max_area * scale**2,
        "input_boundary_vertices": nin,
        "passage_vertices": len(passage),
        "sharp_corners": sharp,
    }
    return Mesh(V, F, tuple(loop_vertices), tuple(loop_arcs), loops, info)


def _check_resolved(P: NDArray[np.float64], d: NDArray[np.float64]) -> None:
    """Refuse a mesh with a triangle (corners P (t, 3, 2), twice its signed area ``d``)
    whose height is within a few roundings of its coordinates: back from Triangle's unit box,
    its corners rounded to float64 near the domain's position, its angles are noise (a tiny
    feature far from the origin).  Compiled, one pass: about 20 ms at 400k triangles."""
    i, edge, rounding = _unresolved(np.ascontiguousarray(P), np.ascontiguousarray(d),
                                    MIN_GAP_ROUNDINGS / 4)
    if i >= 0:
        c = P[i].mean(axis=0)
        raise InvalidDomainError(
            f"the mesh's triangles near ({c[0]:.10g}, {c[1]:.10g}) are {edge:.3g} across, "
            f"too small for float64 at coordinates of magnitude {np.abs(P[i]).max():.3g} "
            f"(it resolves {rounding:.2g}): move the domain near the origin (subtract a "
            "local origin from its coordinates, and add it back to the paths)")


@njit
def _unresolved(P, d, roundings):
    """The first triangle whose height |d| / (longest edge) is at most ``roundings`` times
    float64's rounding of its largest coordinate, with that edge and rounding; -1 if none."""
    for t in range(P.shape[0]):
        big = 0.0
        longest = 0.0
        for i in range(3):
            j = (i + 1) % 3
            big = max(big, abs(P[t, i, 0]), abs(P[t, i, 1]))
            longest = max(longest, math.hypot(P[t, j, 0] - P[t, i, 0],
                                              P[t, j, 1] - P[t, i, 1]))
        rounding = _EPS * big
        if not abs(d[t]) > roundings * rounding * longest:
            return t, longest, rounding
    return -1, 0.0, 0.0


def passage_chords(F, boundary, segments) -> NDArray[np.int64]:
    """Edges (a, b), a < b, between two boundary vertices that are not boundary segments and
    do not close an ear (a triangle with two segment edges): each cuts the interior vertices
    of a passage from wall to wall."""
    F = np.asarray(F, dtype=np.int64)
    S = np.sort(np.asarray(segments, dtype=np.int64), axis=1)
    n = int(max(F.max(), S.max())) + 1
    seg = np.sort(S[:, 0] * n + S[:, 1])
    E = np.stack([F, np.roll(F, -1, axis=1)], axis=2)          # (t, 3, 2)
    key = np.minimum(E[..., 0], E[..., 1]) * n + np.maximum(E[..., 0], E[..., 1])
    j = np.minimum(np.searchsorted(seg, key), len(seg) - 1)
    is_seg = seg[j] == key
    both = boundary[E[..., 0]] & boundary[E[..., 1]]
    ear = boundary[F].all(axis=1) & (is_seg.sum(axis=1) == 2)
    chord = both & ~is_seg & ~ear[:, None]
    ear_keys = key[ear[:, None] & ~is_seg]
    keys = np.setdiff1d(np.unique(key[chord]), ear_keys)
    return np.stack([keys // n, keys % n], axis=1)


def _with_points(A, extra):
    """Triangle's input A with the points ``extra`` added (no segments, marker 0)."""
    if not len(extra):
        return A
    B = dict(A)
    B["vertices"] = np.concatenate([A["vertices"], extra])
    B["vertex_markers"] = np.concatenate([A["vertex_markers"],
                                          np.zeros(len(extra), dtype=np.int64)])
    return B


def _with_passages(tr, A, flags, result, extra):
    """Triangle's ``result`` for input A with the points ``extra``, meshed again with a
    vertex added at the midpoint of each passage chord (:func:`passage_chords`), up to
    :data:`_PASSAGE_ROUNDS` times: (result, all the points added)."""
    for _ in range(_PASSAGE_ROUNDS):
        V, F = result["vertices"], result["triangles"]
        boundary = np.asarray(result["vertex_markers"]).ravel() >= 2
        C = passage_chords(F, boundary, result["segments"])
        if not len(C):
            break
        extra = np.concatenate([extra, V[C].mean(axis=1)])
        result = tr.triangulate(_with_points(A, extra), flags)
    return result, extra


#: Bits per axis of the Hilbert curve of :func:`_locality_order` (4^20 cells).
_HILBERT_BITS = 20


def _locality_order(V: NDArray[np.float64]) -> NDArray[np.int64]:
    """A vertex order in which mesh neighbours have nearby indices: along a Hilbert curve
    through the vertices' bounding square (2^20 cells a side; ties, if any, in the given
    order).

    Measured on the office at k = 204k, the greedy walk's kernel on the same 200 routes: a
    median |i - j| over the mesh edges of 3 (p90 76) against reverse Cuthill-McKee's 300
    (p90 569), and 0.63-0.76x its time (154 vs 244 us with caches flushed between routes).
    Reverse Cuthill-McKee was itself measured 2-3x faster than Triangle's own order.
    """
    V = np.asarray(V, dtype=np.float64)
    lo = V.min(axis=0)
    side = float((V.max(axis=0) - lo).max()) or 1.0
    top = (1 << _HILBERT_BITS) - 1
    Q = np.clip(np.rint((V - lo) / side * top), 0, top).astype(np.int64)
    x, y = Q[:, 0], Q[:, 1]
    d = np.zeros(len(V), dtype=np.int64)
    s = 1 << (_HILBERT_BITS - 1)
    while s:
        rx = (x & s) > 0
        ry = (y & s) > 0
        d += s * s * ((3 * rx.astype(np.int64)) ^ ry.astype(np.int64))
        # Rotate the quadrant so that the curve enters it the standard way.
        x, y = x & (s - 1), y & (s - 1)
        flip = ~ry & rx
        x = np.where(flip, s - 1 - x, x)
        y = np.where(flip, s - 1 - y, y)
        x, y = np.where(ry, x, y), np.where(ry, y, x)
        s >>= 1
    return np.argsort(d, kind="stable")


def _min_angle(V, F, sharp=None) -> float:
    """Smallest angle (degrees) of the triangles F, ignoring angles at the vertices ``sharp``
    (inf if that leaves none).

    The cosines of :func:`_min_angle_plain` in one compiled pass (:func:`_max_cosine`, the
    same operations in the same order), and one arccos of the largest: the same value, as
    arccos decreases.  The mesher checks quality after every Triangle run; numpy took 1.1 s
    for 2 million triangles, 1.5-2.3 s for 3 million (a maze's four runs: 6 s).  Without
    numba, the plain function."""
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    if not HAVE_NUMBA or not len(F):
        return _min_angle_plain(V, F, sharp)
    skip = np.zeros(len(V), dtype=np.bool_)
    if sharp is not None and len(sharp):
        skip[np.asarray(sharp, dtype=np.int64)] = True
    top = _max_cosine(V, F, skip)
    if np.isnan(top):
        return float("nan")
    return float(np.degrees(np.arccos(np.clip(top, -1, 1)))) if top > -np.inf else np.inf


@njit
def _max_cosine(V, F, skip):
    """The largest cosine of a triangle's angle over the corners not at ``skip`` vertices
    (-inf if none): :func:`_min_angle_plain`'s cosine, a.b / (|a| |b|)."""
    top = -np.inf
    for t in range(len(F)):
        for i in range(3):
            c = F[t, i]
            if skip[c]:
                continue
            p = F[t, (i + 1) % 3]
            q = F[t, (i + 2) % 3]
            ax = V[p, 0] - V[c, 0]
            ay = V[p, 1] - V[c, 1]
            bx = V[q, 0] - V[c, 0]
            by = V[q, 1] - V[c, 1]
            d = math.sqrt(ax * ax + ay * ay) * math.sqrt(bx * bx + by * by)
            cosv = (ax * bx + ay * by) / d if d > 0 else np.nan
            if cosv != cosv:  # a degenerate triangle: NaN, as numpy's 0 / 0 and minimum
                return cosv
            if cosv > top:
                top = cosv
    return top


def _min_angle_plain(V, F, sharp=None) -> float:
    """:func:`_min_angle` angle by angle, the tests' reference."""
    P = np.asarray(V, dtype=np.float64)[np.asarray(F)]
    ang = np.empty(P.shape[:2])
    for i in range(3):
        a = P[:, (i + 1) % 3] - P[:, i]
        b = P[:, (i + 2) % 3] - P[:, i]
        with np.errstate(invalid="ignore"):  # 0 / 0: a degenerate triangle gives NaN
            cosv = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1)
                                                 * np.linalg.norm(b, axis=1))
        ang[:, i] = np.degrees(np.arccos(np.clip(cosv, -1, 1)))
    if sharp is not None and len(sharp):
        ang = np.where(np.isin(np.asarray(F), sharp), np.inf, ang)
    return float(ang.min()) if ang.size else np.inf


def _sharp_corners(Vin, Sin, min_angle):
    """Input vertices whose interior angle is below min_angle (they index the mesh too:
    Triangle keeps input vertices first and in order)."""
    nxt = np.empty(len(Vin), dtype=np.int64)
    prv = np.empty(len(Vin), dtype=np.int64)
    nxt[Sin[:, 0]] = Sin[:, 1]
    prv[Sin[:, 1]] = Sin[:, 0]
    a = Vin[prv] - Vin
    b = Vin[nxt] - Vin
    cosv = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    ang = np.degrees(np.arccos(np.clip(cosv, -1, 1)))
    return np.flatnonzero(ang < min_angle + 1e-9)


def _hole_points(domain, loops: BoundaryLoops, centre, scale) -> NDArray[np.float64]:
    """One point strictly inside each hole (for Triangle's hole switch)."""
    import shapely

    holes = loops.loops[1:]
    if not holes:
        return np.zeros((0, 2))
    rings = shapely.linearrings(np.concatenate(holes),
                                indices=np.repeat(np.arange(len(holes)),
                                                  [len(H) for H in holes]))
    p = shapely.get_coordinates(shapely.point_on_surface(shapely.polygons(rings)))
    return (p - np.asarray(centre)) / scale
