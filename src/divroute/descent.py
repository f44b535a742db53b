"""Gradient-descent paths on the dense mesh: greedy walks on the mesh graph and continuous
descent across triangles (paper sections 1, 5 and 5.1).

Greedy walk (``method="mesh"``)
    From the start vertex, step to the neighbour with the smallest ``d_f(y, .)`` until a
    vertex of the goal's triangle is reached.  Distances are computed lazily, in float64, only
    for the vertices the walk looks at (N, the ``evaluated`` count).  A discrete local
    minimum is possible (the continuous theorem does not carry over exactly): the walk then
    runs a best-first search (priority queue on ``d_f``) from the stuck vertex until it finds a
    vertex strictly lower than the stuck one (or a goal vertex), follows the search tree there
    and goes on greedily.  Each greedy step strictly lowers ``d_f`` and each escape ends lower
    than it began, so the walk always ends, at the goal on a connected mesh.

Plateaus
    Where float64 cannot tell two vertices apart (equal finite ``d_f``; in practice where
    every coordinate the target weighs is at :data:`divroute.coordinates.COORD_FLOOR`, far
    from the target in dense clutter, see README "Cluttered maps"), the Euclidean distance to
    the goal point breaks the tie: the walk and the escapes order vertices by ``(d_f,
    |v - goal|)``, so a plateau is crossed towards the goal instead of in vertex-number
    order.  The order stays strict, so the walk still ends.  Measured
    (``benchmarks/results/cluttered.md``, medians): on 512 x 512 grids with 20 / 30 % of the
    cells blocked at random (96 % of the interior coordinates at the floor), taut length /
    optimal 3.02 / 3.25 -> 1.25 / 1.16 and the mesh walk's query 133 / 274 ms -> 2.7 / 2.2 ms;
    in mazes, whose far corridors are plateaus too, the raw walks change (taut paths are
    optimal either way); on maps without ties nothing changes.

Continuous descent (``method="descent"``)
    Coordinates are linear in each triangle, so ``grad phi_j`` is constant there and
    ``grad d_f(y, z) = sum_j f'(phi_j(z) / y_j) grad phi_j`` is exact by the chain rule.  Along
    a segment inside a triangle or along an edge the coordinates are affine, so ``d_f`` is
    convex there and every move is an exact convex line search (bisection of the derivative
    to 1e-12 of the move's length).  The path is a sequence of states (a point in a
    triangle, a point on an edge, a vertex) and moves, each a documented rule:

    * *across a triangle*: the path follows ``-grad d_f`` (evaluated where it is) to the exit
      edge when ``d_f`` still decreases there; within 1e-9 (barycentric) of a corner it is at
      that vertex, else it enters the triangle beyond when that triangle's own descent
      direction points into it.  When ``d_f`` stops decreasing inside the triangle, the path
      stops at the minimum along the ray and turns; a stop within 1e-4 (barycentric) of an
      edge slides along that edge instead, and after more than six turns in a row the path
      goes to the least point of the triangle's edges (stalled if none is lower);
    * *valley along an edge, domain boundary*: when the triangle beyond the exit edge points
      straight back, or the edge is on the boundary (the path never leaves the mesh), the path
      slides along the edge downhill: to its end vertex when ``d_f`` decreases all the way,
      else to the minimum on the edge, where it enters an adjacent triangle whose own
      direction points into it (stalled if none does);
    * *vertices*: leaving a vertex, the path enters the steepest of the incident triangles
      whose own descent direction points into them; if none does, it slides along the
      steepest descending edge (stalled if none descends);
    * *stalls* (the saddles of multiply-connected domains, where the gradient vanishes, and
      the discrete critical points of the piecewise-linear field: a zero or non-finite
      gradient, or a stall above): a best-first search on ``d_f`` from the corners of the
      current triangle finds the interior vertex nearest in that order that is strictly lower
      than ``d_f`` where the path stalled, or a corner of the goal's triangle (as the walk's
      escapes stop at a goal vertex: a stall near the goal can lie below every vertex, the
      piecewise-linear field dipping under its corners); the path follows the search's mesh
      edges there and resumes from that vertex (``info["escapes"]``); a search that has
      spent :func:`escape_budget` evaluations (``20 sqrt(k)``) without one gives up
      (``"escape-limit"``) and the last resort below finishes the route: a basin cut off by
      the boundary (1-cell passages of a grid map) would otherwise be searched whole;
    * *finish*: in the goal's triangle, at one of its corners, or, when the straight segment
      to the goal stays inside, in a triangle around one of its corners, on an edge ending at
      one of its corners or at a corner of those triangles, the path ends with that segment;
    * *plateaus*: when the first vertex that search meets below the stall, in the order
      ``(d_f, distance to the goal)`` of the walk's plateaus (above), is only a tie of
      ``d_f``, the field is flat there and the trace ends (``"plateau"``) as at the last
      resort;
    * *cycles*: the moves can return to one point for ever (a triangle step onto an edge
      whose line search enters the triangle again, at the same point or one a few ulps
      away); after more than :data:`_STILL` moves in a row that stay within the mesh's
      tolerance (1e-9 of its diagonal) of the point where they began, the trace is stalled
      there (``"cycle"``) and escapes as above.  Before this rule such a trace ran
      to ``max_steps`` (measured on a 256 x 256 grid with 10 % of the cells blocked, k =
      200k: 6 of 60 routes, 0.3 s each, 13,600 moves and 600,000 evaluations at one point).
      A trace can also go round among a few points up to a few tenths of a spacing apart
      (measured on a 512 x 512 grid with 30 % blocked, k = 725k: 14 of 200 routes, 0.55-0.75
      s each, up to 1.1 million evaluations): after more than :data:`_CRAWL` moves in a row
      within half the mesh spacing of the point where they began (:func:`crawl_reach`) the
      trace is stalled there as well; such traces tend to cycle again after the escape (up to
      112 escapes seen), so after more than :data:`_CYCLES` cycle stalls the trace ends
      (``"cycle"``) and the last resort finishes the route;
    * *progress*: every :data:`_PROGRESS` moves d_f at the trace's point must be below its
      value at the last such check, else the trace is stalled there (``"cycle"``, as
      above).  Each move's line search never raises d_f, but a trace can keep moving without
      lowering it: on a 512 x 512 grid with 30 % of the cells blocked (k = 725k), 48 of 200
      traces ran to ``max_steps`` (25,000 moves, about 0.1 s each) where d_f stayed at
      690.776, the value of a target coordinate near 1 against the floor of 1e-300, or went
      round near the goal at d_f ~ 1e-20 with rounding noise;
    * *last resort*: after ``max_steps`` moves (default ``20 sqrt(t) + 1000``), or at a stall
      with no lower vertex, it finishes with the greedy mesh walk from the current triangle
      (with legs through a triangle corner where a straight leg would leave); ``stuck``
      counts the escapes, this fallback and the walk's own escapes, ``info["fallback"]``
      names the reason.

    The descent is compiled (numba, the GIL released) for the built-in divergences, which
    the kernel knows by an integer code (:data:`KERNEL_CODES`); a custom f, a target with a
    zero coordinate and a missing numba take the plain-Python twin
    (:meth:`MeshDescent.route_descent_reference`), the tests' reference.  The twins do the
    same floating-point operations (elementwise, with dot products summed in index order,
    never a BLAS product, whose rounding depends on the CPU), so they give the same path and
    counts bit for bit, except where numpy's logarithm and libm's differ in the last bit (the
    values of KL and reverse KL, reverse KL's coefficients) and in two small BLAS products of
    the plain twin's helpers (:meth:`divroute.mesh.Mesh.onto_triangle` for a goal located
    from the boundary sliver, the nearest corner in a leg through a corner).

Whether a straight leg (to or from a query point) "stays inside" is decided by walking it
through the mesh (:func:`divroute.walk.segment_inside`, the closed meshed domain to 1e-9 of
its diagonal), never by a shared geometry, so one engine serves many threads, each with its
own :class:`divroute.query.Workspace`.
"""

from __future__ import annotations

import heapq
import math
import threading

import numpy as np
from numpy.typing import NDArray

from ._jit import HAVE_NUMBA, njit, njit_dot
from .divergence import Divergence, _l2_weights, affine_transform, affine_weights, naive_distance
from .errors import NoPathError
from .mesh import barycentric_point as _bary
from .path import PathResult, _length, polyline_length
from .query import Query, Workspace
from .taut import _kernel_arrays, _pull_route
from .walk import _walk as _segment_walk
from .walk import segment_inside

# --------------------------------------------------------------------------- greedy walk

#: The kernels' arguments for "no tie-break": no vertices, no goal point.
_NO_TIE = (np.zeros((0, 2)), 0.0, 0.0)

@njit_dot
def _walk_kernel(indptr, indices, T, row, has_row, a, w, starts, goals, dist, stamp, seen,
                 parent, qid, epoch0, V, gx, gy):
    counters = np.zeros(3, np.int64)  # evaluated, stuck, escape-visited
    n = T.shape[1]
    tie = len(V) > 0  # ties of d_f broken by the distance to (gx, gy): see the module

    # Strategy: the lazy float64 distance of a vertex, a + row_v + T_v . w, cached for this
    # query through stamp/dist (no per-query reset of k-sized arrays).  An inner function
    # numba inlines; a separate jitted function measured 10x slower per evaluation.
    def ev(v):
        if stamp[v] != qid:
            s = a
            if has_row:
                s += row[v]
            for j in range(n):
                s += T[v, j] * w[j]
            if s != s:  # NaN from -inf * 0: a zero coordinate where the target has none
                s = np.inf
            dist[v] = s
            stamp[v] = qid
            counters[0] += 1
        return dist[v]

    def eu(v):
        if tie:
            return math.hypot(V[v, 0] - gx, V[v, 1] - gy)
        return 0.0

    def lower(d, e, dref, eref):
        # (d, e) < (dref, eref), the tie only among finite values
        return d < dref or (tie and d == dref and d < np.inf and e < eref)

    def is_goal(v):
        for g in goals:
            if g == v:
                return True
        return False

    cur = starts[0]
    dcur = np.inf
    ecur = np.inf
    for s0 in starts:  # start at the lowest of the candidate vertices
        ds = ev(s0)
        es = eu(s0)
        if lower(ds, es, dcur, ecur):
            cur = s0
            dcur = ds
            ecur = es
    path = [cur]
    epoch = epoch0
    while not is_goal(cur):
        best = -1
        dbest = dcur
        ebest = ecur
        for p in range(indptr[cur], indptr[cur + 1]):
            u = indices[p]
            du = ev(u)
            if du < dbest or (tie and du == dbest and du < np.inf):
                e = eu(u)
                if lower(du, e, dbest, ebest):
                    dbest = du
                    ebest = e
                    best = u
        if best >= 0:
            cur = best
            dcur = dbest
            ecur = ebest
            path.append(cur)
            continue
        # Stuck: best-first search from cur for a strictly lower vertex or a goal vertex.
        counters[1] += 1
        epoch += 1
        seen[cur] = epoch
        parent[cur] = -1
        heap = [(0.0, 0.0, cur)]
        heap.pop()
        for p in range(indptr[cur], indptr[cur + 1]):
            u = indices[p]
            seen[u] = epoch
            parent[u] = cur
            # Boundary vertices (d = inf) are searched through too, last: across a corridor
            # one triangle wide, interior vertices are joined only through them.
            heapq.heappush(heap, (ev(u), eu(u), u))
        found = -1
        while len(heap) > 0:
            d, e, v = heapq.heappop(heap)
            counters[2] += 1
            if lower(d, e, dcur, ecur) or is_goal(v):
                found = v
                break
            for p in range(indptr[v], indptr[v + 1]):
                u = indices[p]
                if seen[u] != epoch:
                    seen[u] = epoch
                    parent[u] = v
                    heapq.heappush(heap, (ev(u), eu(u), u))
        if found < 0:
            break
        chain = [found]
        v = parent[found]
        while v != cur:
            chain.append(v)
            v = parent[v]
        for i in range(len(chain) - 1, -1, -1):
            path.append(chain[i])
        cur = found
        dcur = dist[found]
        ecur = eu(found)
    out = np.empty(len(path), np.int64)
    for i in range(len(path)):
        out[i] = path[i]
    return out, counters, epoch


def greedy_walk_reference(neighbours, distance, starts, goals, tiebreak=None
                          ) -> tuple[list[int], int, int]:
    """Plain-Python twin of the greedy walk, for any ``distance(v) -> float`` (float64).

    The walk starts at the lowest of the candidate vertices ``starts``; ``tiebreak(v) ->
    float`` (the distance to the goal point) orders vertices of equal finite distance
    (module docstring, "Plateaus"), None keeps the first in neighbour order.  Returns the
    visited vertices, the number of distinct vertices evaluated, and the number of escapes.
    Used for a generic f and as the tests' reference.
    """
    goals = set(int(g) for g in goals)
    cache: dict[int, float] = {}

    def d(v):
        if v not in cache:
            val = float(distance(v))
            cache[v] = np.inf if np.isnan(val) else val
        return cache[v]

    def e(v):
        return 0.0 if tiebreak is None else float(tiebreak(v))

    def lower(dv, ev, dref, eref):
        return dv < dref or (tiebreak is not None and dv == dref < np.inf and ev < eref)

    starts = [int(v) for v in starts]
    cur, dcur, ecur = starts[0], np.inf, np.inf
    for v in starts:  # the lowest of them, the first of equals
        if lower(d(v), e(v), dcur, ecur):
            cur, dcur, ecur = v, d(v), e(v)
    dcur = d(cur)
    path = [cur]
    stuck = 0
    while cur not in goals:
        best, dbest, ebest = -1, dcur, ecur
        for u in neighbours(cur):
            du = d(u)
            if du < dbest or (tiebreak is not None and du == dbest < np.inf):
                eu = e(u)
                if lower(du, eu, dbest, ebest):
                    best, dbest, ebest = u, du, eu
        if best >= 0:
            cur, dcur, ecur = best, dbest, ebest
            path.append(cur)
            continue
        stuck += 1
        parent = {cur: -1}
        heap = []
        for u in neighbours(cur):
            parent[u] = cur
            heapq.heappush(heap, (d(u), e(u), u))
        found = -1
        while heap:
            dv, ev, v = heapq.heappop(heap)
            if lower(dv, ev, dcur, ecur) or v in goals:
                found = v
                break
            for u in neighbours(v):
                if u not in parent:
                    parent[u] = v
                    heapq.heappush(heap, (d(u), e(u), u))
        if found < 0:
            break
        chain = [found]
        while parent[chain[-1]] != cur:
            chain.append(parent[chain[-1]])
        path.extend(reversed(chain))
        cur, dcur, ecur = found, d(found), e(found)
    return path, len(cache), stuck


class MeshDescent:
    """Lazy, float64 distance evaluation on the mesh, and the two mesh path methods.

    Read-only after construction, except for the cache of per-divergence transforms (guarded
    by a lock); the per-query scratch comes from the caller's :class:`Workspace`, so threads
    can share one engine.

    Parameters
    ----------
    mesh : Mesh
    coordinates : (k, n) float64
    segment_lengths : (n,) for the L2 baseline
    engine_name : str, the key of this engine's queries in a workspace
        (``ws.touched(engine_name)``): "mesh" for the reduced coordinates, "full" for the
        full Poisson kernel
    """

    def __init__(self, mesh, coordinates: NDArray[np.float64], segment_lengths=None, *,
                 engine_name: str = "mesh") -> None:
        self.mesh = mesh
        self.Phi = coordinates
        self.segment_lengths = segment_lengths
        self.engine_name = engine_name
        # The vertex adjacency (indptr, indices) is read from mesh.topology on first use
        # (the properties below), not here: Planner.prepare builds this engine and its
        # transform on a helper thread while the main thread builds the topology.
        self._init_cache()

    @property
    def indptr(self) -> NDArray[np.int64]:
        return self.mesh.topology.indptr

    @property
    def indices(self) -> NDArray[np.int64]:
        return self.mesh.topology.indices

    def _init_cache(self) -> None:
        self._transforms: dict[str, tuple] = {}
        self._lock = threading.Lock()
        self._kernel_arrays: tuple | None = None

    def __getstate__(self) -> dict:
        """Without the transform cache, its lock and the kernel's array tuple (rebuilt on
        demand)."""
        return {k: v for k, v in self.__dict__.items()
                if k not in ("_transforms", "_lock", "_kernel_arrays")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._init_cache()

    @property
    def nbytes(self) -> int:
        """Bytes of the cached transforms, and of the coordinates when they are the engine's
        own (the full kernel); the topology and gradients belong to the mesh."""
        own = 0 if self.engine_name == "mesh" else int(self.Phi.nbytes)
        return own + int(sum(T.nbytes + (0 if r is None else r.nbytes)
                             for T, r in list(self._transforms.values())))

    def transform(self, div: Divergence):
        """float64, row-major transform of the affine form (cached per divergence)."""
        hit = self._transforms.get(div.name)
        if hit is None:
            with self._lock:
                hit = self._transforms.get(div.name)
                if hit is None:
                    T, row = affine_transform(div, self.Phi, self.segment_lengths)
                    hit = self._transforms[div.name] = (np.ascontiguousarray(T), row)
        return hit

    def neighbours(self, v: int) -> NDArray[np.int64]:
        return self.indices[self.indptr[v]:self.indptr[v + 1]]

    def vertex_distance(self, div: Divergence, y: NDArray[np.float64], v) -> NDArray[np.float64]:
        return naive_distance(div, y, self.Phi[np.atleast_1d(v)], self.segment_lengths)

    # -- the greedy walk -----------------------------------------------------------------
    def walk(self, div: Divergence, y: NDArray[np.float64], starts, goals, ws: Workspace,
             toward=None) -> tuple:
        """Greedy walk from the lowest of the vertices ``starts`` to any of ``goals``:
        (vertices, evaluated, stuck).  ``toward`` (the goal point) breaks ties of equal
        finite distance by the Euclidean distance to it (module docstring, "Plateaus");
        None keeps the first in neighbour order.  The evaluated vertices are stamped in
        ``ws`` under this engine's name."""
        goals = np.asarray(goals, dtype=np.int64)
        starts = np.atleast_1d(np.asarray(starts, dtype=np.int64))
        if not len(starts):  # the kernel would read starts[0] out of bounds (a segfault)
            raise NoPathError("the greedy walk has no start vertex")
        qid = ws.new_query(self.engine_name)
        if div.transform is None or np.any(y <= 0):
            def distance(v):
                ws.stamp[v] = qid
                return self.vertex_distance(div, y, v)[0]

            tiebreak = None if toward is None else self._tiebreak(toward)
            path, ev, stuck = greedy_walk_reference(
                lambda v: self.neighbours(v).tolist(), distance, starts, goals, tiebreak)
            return np.asarray(path, np.int64), ev, stuck
        T, row = self.transform(div)
        a, w = affine_weights(div, y, self.segment_lengths)
        has_row = row is not None
        r = row if has_row else np.zeros(1)
        V, gx, gy = _NO_TIE if toward is None else (self.mesh.vertices, float(toward[0]),
                                                    float(toward[1]))
        path, counters, ws.epoch = _walk_kernel(
            self.indptr, self.indices, T, r, has_row, float(a), np.ascontiguousarray(w),
            starts, goals, ws.dist, ws.stamp, ws.seen, ws.parent, qid, ws.epoch, V, gx, gy)
        return path, int(counters[0]), int(counters[1])

    def _tiebreak(self, toward):
        """``v -> |V[v] - toward|``, computed as the kernel does (``math.hypot``)."""
        V, gx, gy = self.mesh.vertices, float(toward[0]), float(toward[1])
        return lambda v: math.hypot(V[v, 0] - gx, V[v, 1] - gy)

    def _final_leg(self, v: int, tri: int, point) -> list:
        """Points from vertex v (next to triangle ``tri``, which holds ``point``) to the
        point, inside the domain: straight when the mesh walk finds that segment inside,
        else through the nearest corner of ``tri`` that v is joined to (an edge), then
        straight across that triangle."""
        V, F = self.mesh.vertices, self.mesh.triangles
        point = np.asarray(point, float)[None]
        if segment_inside(self.mesh, self.mesh.onto_triangle(tri, point[0]), V[v], tri):
            return [point]
        corners = F[tri]
        linked = [c for c in corners if c == v or c in set(self.neighbours(v).tolist())]
        c = min(linked, key=lambda c: np.linalg.norm(V[c] - V[v])) if linked else corners[0]
        return [V[c][None], point]

    def _walk_field(self, div: Divergence, y: NDArray[np.float64]) -> tuple:
        """The walk's distances as the compiled kernels take them: (T, row, has_row, a, w)
        of the affine form (the transform built on first use)."""
        T, row = self.transform(div)
        a, w = affine_weights(div, y, self.segment_lengths)
        has_row = row is not None
        return T, row if has_row else np.zeros(1), has_row, float(a), np.ascontiguousarray(w)

    def _walk_inputs(self) -> tuple:
        """The mesh tuple of the compiled walk (:func:`_walk_route`): the descent's
        (:meth:`_kernel_inputs`) once it is made, else the same with an empty array for the
        barycentric gradients, which the walk does not read (so the mesh walk does not
        build them, and both take one compiled signature)."""
        hit = self._kernel_arrays
        if hit is not None:
            return hit[0]
        m = self.mesh
        T = m.topology
        return tuple(np.ascontiguousarray(a) for a in (
            m.vertices, m.triangles, _NO_GRADIENTS, T.nbr, T.vt_ptr, T.vt_idx, T.indptr,
            T.indices, m.is_boundary))

    def route_mesh(self, q: Query, ws: Workspace, nav=None) -> PathResult:
        """The greedy mesh walk for query q (``seconds`` is left to the caller's clock).

        Compiled in one call (:func:`_walk_route`: the walk, both legs and the length) for a
        divergence with an affine transform and a target with no zero coordinate, else the
        plain twin :meth:`route_mesh_reference`: the same path and counts (see the module
        docstring for the last bits of two helpers' products, which may decide a leg).

        Given the navmesh ``nav`` (and ends in triangles: not in the boundary sliver), the
        same call also pulls the path taut (:func:`_walk_route_taut`): ``points`` and
        ``length`` are then the taut path's, the walk's in ``raw_points`` / ``raw_length``
        (``raw_points is not points`` says the pull went through; where it did not, the
        caller pulls)."""
        div, y = q.divergence, q.target
        if div.transform is None or (y <= 0).any():
            return self.route_mesh_reference(q, ws)
        field = self._walk_field(div, y)
        qid = ws.new_query(self.engine_name)
        start = q.start
        args = (self._walk_inputs(), field, float(start[0]), float(start[1]), q.start_tri,
                np.asarray(q.goal, dtype=np.float64), q.goal_tri, float(self.mesh.tolerance),
                ws.dist, ws.stamp, ws.seen, ws.parent, qid, ws.epoch)
        pulled = None
        if nav is not None and not any(q.in_sliver):
            P, verts, c, reached, length, ws.epoch, ok, T, taut_length = _walk_route_taut(
                *args, _kernel_arrays(nav))
            if ok:
                pulled = (T, taut_length)
        else:
            P, verts, c, reached, length, ws.epoch = _walk_route(*args)
        if not reached:
            raise NoPathError(f"no path on the mesh from {tuple(q.start)} to "
                              f"{tuple(q.goal)}: they are not connected")
        points, plen = pulled or (P, length)  # unpulled: raw_points is points
        return PathResult(points, plen, len(verts) - 1, int(c[0]), int(c[1]), 0.0, True,
                          self.engine_name, verts, raw_points=P, raw_length=length)

    def route_mesh_reference(self, q: Query, ws: Workspace) -> PathResult:
        """Plain twin of :meth:`route_mesh`: the walk by :meth:`walk` (compiled, or plain for
        a custom f), the legs by :meth:`_final_leg`; the tests' reference."""
        # The walk ends on any interior vertex of, or next to, the goal's triangle: the
        # lowest vertex near the goal need not be a corner of its triangle.
        mesh = self.mesh
        goals = mesh.interior_corners(q.goal_tri, ring=True)
        verts, evaluated, stuck = self.walk(q.divergence, q.target,
                                            mesh.interior_corners(q.start_tri), goals, ws,
                                            toward=q.goal)
        reached = int(verts[-1]) in set(goals.tolist())
        if not reached:
            raise NoPathError(f"no path on the mesh from {tuple(q.start)} to "
                              f"{tuple(q.goal)}: they are not connected")
        # The walk may start on a vertex next to the start's triangle, not of it: the first
        # leg, like the last, goes through a corner when the straight one would leave.
        first = self._final_leg(int(verts[0]), q.start_tri, q.start)[::-1]
        pts = [*first, mesh.vertices[verts]]
        pts += self._final_leg(int(verts[-1]), q.goal_tri, q.goal)
        P = np.concatenate(pts)
        return PathResult(P, polyline_length(P), len(verts) - 1, evaluated, stuck, 0.0,
                          reached, self.engine_name, verts)

    # -- continuous descent ----------------------------------------------------------------
    def _coefficients(self, div: Divergence, phi, y):
        """``c_j`` with ``grad d = sum_j c_j grad phi_j`` (chain rule)."""
        if div.name == "l2":
            w = self.segment_lengths / self.segment_lengths.sum() if \
                self.segment_lengths is not None else np.full(len(y), 1.0 / len(y))
            return 2.0 * (phi - y) / w
        with np.errstate(all="ignore"):
            return div.derivative(np.maximum(phi, 1e-300) / y)

    def _kernel_inputs(self) -> tuple:
        """The mesh and coordinate arrays of the descent kernel, C-contiguous, made once (two
        threads making them at once make the same tuple)."""
        hit = self._kernel_arrays
        if hit is None:
            m = self.mesh
            T = m.topology
            mesh = (m.vertices, m.triangles, m.barycentric_gradients, T.nbr, T.vt_ptr,
                    T.vt_idx, T.indptr, T.indices, m.is_boundary)
            mesh = tuple(np.ascontiguousarray(a) for a in mesh)
            Phi = np.ascontiguousarray(self.Phi, dtype=np.float64)
            wl2 = np.ascontiguousarray(_l2_weights(self.segment_lengths, Phi.shape[1]))
            hit = self._kernel_arrays = (mesh, Phi, wl2)
        return hit

    def route_descent(self, q: Query, ws: Workspace, *, max_steps: int | None = None
                      ) -> PathResult:
        """Continuous gradient descent for query q (rules in the module docstring;
        ``seconds`` is left to the caller's clock).

        Compiled (:func:`_trace_kernel`, then :func:`_walk_route` when the trace falls
        back) for the built-in divergences; a custom f, a target with a zero coordinate or
        a missing numba take the plain twin :meth:`route_descent_reference`.  Both give the
        same path, counts and info (see the module docstring for the exceptions, in the last
        bit of a logarithm or of two helpers' products).  The kernel's scratch is allocated
        per call; the escapes' searches mark ``ws.seen`` / ``ws.parent`` with new
        ``ws.epoch`` values, and the fallback walk stamps ``ws`` under this engine's name, as
        :meth:`walk` does.
        """
        div, y = q.divergence, q.target
        if not (HAVE_NUMBA and div.is_builtin and bool(np.all(y > 0))):
            return self.route_descent_reference(q, ws, max_steps=max_steps)
        m = self.mesh
        max_steps = max_steps or 20 * int(np.sqrt(len(m.triangles))) + 1000
        mesh, Phi, wl2 = self._kernel_inputs()
        fld = (Phi, KERNEL_CODES[div.name], np.ascontiguousarray(y, dtype=np.float64), wl2,
               float(div.f0), float(div.fstar0))
        goal = np.asarray(q.goal, dtype=np.float64)
        goal_tri, tol = int(q.goal_tri), float(m.tolerance)
        P, c, last_tri, reason, ws.epoch = _trace_kernel(
            mesh, fld, np.asarray(q.start, dtype=np.float64), goal, int(q.start_tri), goal_tri,
            tol, (int(max_steps), escape_budget(m.n_vertices), crawl_reach(m), int(_CRAWL),
                  int(_CYCLES), int(_PROGRESS)), ws.seen, ws.parent, ws.epoch)
        evaluated, escapes, reached = int(c[0]), int(c[3]), bool(c[4])
        stuck = escapes
        if not reached:
            # Last resort: the greedy mesh walk from here (counted as stuck), on the affine
            # transform (built on first use, as the walk does).
            walk_field = self._walk_field(div, y)
            qid = ws.new_query(self.engine_name)
            tail, _, wc, reached, _, ws.epoch = _walk_route(
                mesh, walk_field, float(P[-1, 0]), float(P[-1, 1]), int(last_tri), goal,
                goal_tri, tol, ws.dist, ws.stamp, ws.seen, ws.parent, qid, ws.epoch)
            evaluated += int(wc[0])
            stuck += 1 + int(wc[1])
            P = np.concatenate([P, tail[1:]])  # tail[0] is z, where P ends
        P = _dedupe(P)
        return PathResult(P, polyline_length(P), len(P) - 1, evaluated, stuck, 0.0,
                          bool(reached), "descent",
                          info={"edge_steps": int(c[1]), "line_searches": int(c[2]),
                                "escapes": escapes,
                                "fallback": _REASONS[reason] if stuck > escapes else ""})

    def route_descent_reference(self, q: Query, ws: Workspace, *,
                                max_steps: int | None = None) -> PathResult:
        """Plain-Python twin of :meth:`route_descent` (the moves of :class:`_Tracer`), for a
        custom f and as the tests' reference."""
        div, y = q.divergence, q.target
        start_tri, goal_tri = q.start_tri, q.goal_tri
        tracer = _Tracer(self, div, y, toward=q.goal)
        m = self.mesh
        V, F = m.vertices, m.triangles
        vt_ptr, vt_idx = m.topology.vt_ptr, m.topology.vt_idx
        goal = np.asarray(q.goal, dtype=np.float64)
        on_goal = m.onto_triangle(goal_tri, goal)  # the goal, or where it was located
        goal_corners = set(F[goal_tri].tolist())
        goal_zone = set(np.concatenate([vt_idx[vt_ptr[v]:vt_ptr[v + 1]]
                                        for v in F[goal_tri]]).tolist())
        goal_ring = set(F[sorted(goal_zone)].ravel().tolist())
        max_steps = max_steps or 20 * int(np.sqrt(len(F))) + 1000
        state = ("tri", int(start_tri), np.asarray(q.start, dtype=np.float64))
        pts = [state[2]]
        reached, reason, last_tri = False, "max-steps", int(start_tri)
        # The cycles rules: moves in a row that stay within tol of (ax, ay), within reach of
        # (bx, by) (module docstring).
        escapes = still = crawl = cycles = moved = 0
        tol, reach = m.tolerance, crawl_reach(m)
        ax = bx = state[2][0]
        ay = by = state[2][1]
        checked = np.inf  # d_f at the last progress check
        for _ in range(max_steps):
            kind = state[0]
            if kind == "tri":
                _, t, z = state
                last_tri = t
                if t == goal_tri or (t in goal_zone and segment_inside(m, z, on_goal, t)):
                    reached = True
                    break
                state = tracer.triangle_step(t, z)
            elif kind == "edge":
                _, ea, eb, z = state
                last_tri = int(tracer._edge_triangles(ea, eb)[0])
                if (ea in goal_corners or eb in goal_corners) and segment_inside(
                        m, z, on_goal, last_tri):
                    reached = True
                    break
                state = tracer.edge_step(ea, eb, z)
            else:
                v = state[1]
                last_tri = int(vt_idx[vt_ptr[v]])
                if v in goal_corners or (v in goal_ring and segment_inside(
                        m, V[v], on_goal, last_tri)):
                    reached = True
                    break
                state = tracer.vertex_step(v)
            if state[0] != "stuck":
                z = state[-1] if state[0] != "vertex" else V[state[1]]
                still, ax, ay = _held(z[0], z[1], ax, ay, tol, still)
                crawl, bx, by = _held(z[0], z[1], bx, by, reach, crawl)
                if still > _STILL or crawl > _CRAWL:
                    state = ("stuck", "cycle")
                moved += 1
                if moved >= _PROGRESS and state[0] != "stuck":
                    moved = 0
                    if state[0] == "tri":
                        t = state[1]
                    elif state[0] == "vertex":
                        t = int(vt_idx[vt_ptr[state[1]]])
                    else:
                        t = int(tracer._edge_triangles(state[1], state[2])[0])
                    d = tracer.value(_mix_corners(_bary(V[F[t]], z), tracer.Phi[F[t]]))
                    if d < checked:
                        checked = d
                    else:
                        state = ("stuck", "cycle")
            if state[0] == "stuck":
                # A discrete critical point (the continuous field has none but saddles):
                # escape by best-first search to a strictly lower vertex, then go on.
                still = crawl = moved = 0
                checked = np.inf
                if state[1] == "cycle":
                    cycles += 1
                    if cycles > _CYCLES:
                        reason = "cycle"
                        break
                z = pts[-1]
                chain = tracer.escape(z, last_tri, goal_corners)
                if chain is None or isinstance(chain, str):
                    reason = state[1] if chain is None else chain
                    break
                escapes += 1
                pts.extend(V[chain])
                state = ("vertex", int(chain[-1]))
                continue
            pts.append(z)
        stuck = escapes
        evaluated = tracer.evaluated
        if reached:
            pts.append(goal)
        else:
            # Last resort: the greedy mesh walk from here (counted as stuck).
            stuck += 1
            z = pts[-1]
            starts = m.interior_corners(last_tri)
            goals = m.interior_corners(goal_tri, ring=True)
            verts, ev, st = self.walk(div, y, starts, goals, ws, toward=goal)
            evaluated += ev
            stuck += st
            # From z to the walk's first vertex, through a corner of z's triangle if need be.
            lead = self._final_leg(int(verts[0]), last_tri, z)[::-1][1:]
            pts.extend(p[0] for p in lead)
            pts.extend(V[verts])
            pts.extend(p[0] for p in self._final_leg(int(verts[-1]), goal_tri, goal))
            reached = int(verts[-1]) in set(goals.tolist())
        P = _dedupe(np.asarray(pts))
        return PathResult(P, polyline_length(P), len(P) - 1, evaluated, stuck, 0.0, reached,
                          "descent",
                          info={"edge_steps": tracer.edge_steps, "line_searches":
                                tracer.line_searches, "escapes": escapes,
                                "fallback": reason if stuck > escapes else ""})


class _Tracer:
    """The moves of continuous descent; each returns the next state.

    States: ``("tri", t, z)`` at point z in triangle t, ``("edge", a, b, z)`` on edge ab,
    ``("vertex", v)``, and ``("stuck", reason)``.  The coordinates are affine along any
    segment inside a triangle or along an edge, so ``d_f`` is convex there and every move
    is an exact convex line search: ``d_f`` never increases.  A trace can still stall in a
    two-state cycle at one point, a triangle step onto an edge whose line search enters the
    triangle again (measured at k = 5000 on 50 seeded pairs: 4 KL and 10 Hellinger routes on
    the office, 11 Hellinger routes on the spiral, 4 on holes5); the *cycles* rule of the
    module docstring ends it (the route's loop counts the moves that stay put).

    The products over corners and coordinates are written out elementwise and the dot
    products over the n coordinates summed in index order (:func:`_ordered_sum`): numpy's
    BLAS products (``@``) round in an order that depends on the CPU's kernel, and the trace
    amplifies last-bit differences in its valleys (measured: from 1e-15 to 1e-9 within 50
    moves), so the compiled twin, which repeats these operations, could not match them.
    """

    def __init__(self, engine: MeshDescent, div: Divergence, y, toward=None) -> None:
        self.e = engine
        self.div = div
        self.y = y
        self.toward = None if toward is None else (float(toward[0]), float(toward[1]))
        T = engine.mesh.topology
        self.G = engine.mesh.barycentric_gradients
        self.nbr, self.vt_ptr, self.vt_idx = T.nbr, T.vt_ptr, T.vt_idx
        self.V = engine.mesh.vertices
        self.F = engine.mesh.triangles
        self.Phi = engine.Phi
        self.evaluated = 0
        self.edge_steps = 0
        self.line_searches = 0
        self.in_triangle = 0
        self.budget = escape_budget(len(self.V))

    def coef(self, phi):
        self.evaluated += 1
        return self.e._coefficients(self.div, phi, self.y)

    def slope(self, phi, r) -> float:
        """``coef(phi) . r``: the derivative of d_f along r at coordinates phi."""
        return float(_ordered_sum(self.coef(phi) * r))

    def _gradient_rows(self, t):
        """(2, n): ``G[t].T @ Phi[F[t]]``, the gradients of the coordinates in triangle t."""
        G = self.G[t]
        return np.stack([_mix_corners(G[:, 0], self.Phi[self.F[t]]),
                         _mix_corners(G[:, 1], self.Phi[self.F[t]])])

    def _gradient(self, gphi, c):
        """(2,) ``gphi @ c``: the gradient of d_f from coefficients c."""
        return _ordered_sum(gphi * c)

    def _search(self, phi0, r, s_max):
        """Minimiser of the convex ``s -> d(phi0 + s r)`` on [0, s_max] (derivative bisection)."""
        self.line_searches += 1
        lo, hi = 0.0, s_max
        for _ in range(48):
            mid = 0.5 * (lo + hi)
            if self.slope(phi0 + mid * r, r) < 0:
                lo = mid
            else:
                hi = mid
            if hi - lo <= 1e-12 * s_max:
                break
        return lo

    def _enters(self, t, z, back_corner):
        """Descent direction of triangle t at z, if it points into t across the edge
        opposite ``back_corner`` (else None)."""
        phi = _mix_corners(_bary(self.V[self.F[t]], z), self.Phi[self.F[t]])
        g = self._gradient(self._gradient_rows(t), self.coef(phi))
        return g if _dot2(self.G[t][back_corner], -g) > 0 else None

    def triangle_step(self, t, z):
        V, F, G = self.V, self.F, self.G
        lam = _bary(V[F[t]], z)
        phi = _mix_corners(lam, self.Phi[F[t]])
        gphi = self._gradient_rows(t)
        g = self._gradient(gphi, self.coef(phi))
        gn = float(np.hypot(g[0], g[1]))
        if not (np.isfinite(gn) and gn > 0):
            return ("stuck", "zero-gradient")
        direction = -g / gn
        rate = np.array([_dot2(G[t][i], direction) for i in range(3)])
        with np.errstate(divide="ignore", invalid="ignore"):
            s_exit = np.where(rate < 0, -lam / rate, np.inf)
        i = int(np.argmin(s_exit))
        s = float(s_exit[i])
        r = gphi[0] * direction[0] + gphi[1] * direction[1]
        if self.slope(np.maximum(phi + s * r, 0.0), r) < 0:
            z_new = z + s * direction
            self.in_triangle = 0
            lam_new = _bary(V[F[t]], z_new)
            close = np.flatnonzero(lam_new > 1 - 1e-9)
            if len(close):
                return ("vertex", int(F[t][close[0]]))
            a, b = int(F[t][(i + 1) % 3]), int(F[t][(i + 2) % 3])
            nb = int(self.nbr[t, i])
            if nb >= 0 and self._enters(nb, z_new, _corner_opposite(F[nb], a, b)) is not None:
                return ("tri", nb, z_new)
            return ("edge", a, b, z_new)  # a valley along ab, or the domain's boundary
        # The minimum along the ray is inside the triangle: stop there, turn, go on.
        self.in_triangle += 1
        if self.in_triangle > 6:
            # Zig-zagging: settle where the triangle's minimum is (d is convex on it).
            return self._triangle_minimum(t, z, phi)
        s_star = self._search(phi, r, s)
        z_new = z + s_star * direction
        lam_new = _bary(V[F[t]], z_new)
        i = int(np.argmin(lam_new))
        if lam_new[i] < 1e-4:
            # Converging onto an edge (a valley): slide along it instead of zig-zagging.
            a, b = int(F[t][(i + 1) % 3]), int(F[t][(i + 2) % 3])
            e = V[b] - V[a]
            u = float(np.clip(_dot2(z_new - V[a], e) / _dot2(e, e), 0.0, 1.0))
            return ("edge", a, b, V[a] + u * e)
        return ("tri", t, z_new)

    def value(self, phi):
        """``d_f(y, .)`` at coordinates phi."""
        self.evaluated += 1
        with np.errstate(all="ignore"):
            if self.div.name == "l2":
                return float(naive_distance(self.div, self.y, phi[None],
                                            self.e.segment_lengths)[0])
            return float(np.sum(self.y * self.div.f(np.maximum(phi, 1e-300) / self.y)))

    def _triangle_minimum(self, t, z, phi):
        """Where d_f is least on triangle t: an edge point (slide there) or the interior
        point z reached by the zig-zag (a discrete critical point: stuck)."""
        V, F = self.V, self.F
        best, best_d = None, self.value(phi)
        for i in range(3):
            a, b = int(F[t][(i + 1) % 3]), int(F[t][(i + 2) % 3])
            L = float(np.hypot(*(V[b] - V[a])))
            r = (self.Phi[b] - self.Phi[a]) / L
            s = self._search(self.Phi[a], r, L)
            d = self.value(self.Phi[a] + s * r)
            if d < best_d:
                best, best_d = (a, b, V[a] + (s / L) * (V[b] - V[a])), d
        self.in_triangle = 0
        if best is None:
            return ("stuck", "triangle-minimum")
        return ("edge", *best)

    def edge_step(self, a, b, z):
        """Slide along edge ab from z, downhill, to an end or to the minimum on the edge."""
        V = self.V
        self.edge_steps += 1
        e = V[b] - V[a]
        L = float(np.hypot(*e))
        u = float(np.clip(_dot2(z - V[a], e) / (L * L), 0.0, 1.0))
        phi = (1 - u) * self.Phi[a] + u * self.Phi[b]
        r = (self.Phi[b] - self.Phi[a]) / L
        D = self.slope(phi, r)
        if D < 0:
            end, s_max, direction = b, (1 - u) * L, e / L
        elif D > 0:
            end, s_max, direction, r = a, u * L, -e / L, -r
        else:
            return ("stuck", "edge-minimum")
        if s_max <= 0:
            return ("vertex", int(end))
        if self.slope(np.maximum(phi + s_max * r, 0.0), r) < 0:
            return ("vertex", int(end))
        s_star = self._search(phi, r, s_max)
        z_new = z + s_star * direction
        for t in self._edge_triangles(a, b):
            if self._enters(t, z_new, _corner_opposite(self.F[t], a, b)) is not None:
                return ("tri", t, z_new)
        return ("stuck", "edge-minimum")

    def _edge_triangles(self, a, b):
        ta = self.vt_idx[self.vt_ptr[a]:self.vt_ptr[a + 1]]
        tb = self.vt_idx[self.vt_ptr[b]:self.vt_ptr[b + 1]]
        return np.intersect1d(ta, tb)

    def escape(self, z, t, goals=frozenset()):
        """Vertices from triangle t's corners to the nearest (by best-first order on d_f)
        interior vertex strictly lower than d_f at z, or in ``goals`` (the corners of the
        goal's triangle); None if there is none; ``"plateau"`` when the first vertex below
        (d_f, distance to the goal) at z is only a tie of d_f (the trace then ends: the field
        is flat here, the mesh walk goes on); ``"escape-limit"`` once it has spent
        ``self.budget`` evaluations."""
        e, F, V = self.e, self.F, self.V
        spent = self.evaluated
        is_b = e.mesh.is_boundary
        d0 = self.value(_mix_corners(_bary(self.V[F[t]], z), self.Phi[F[t]]))
        if self.toward is None:
            def ed(x, y):
                return 0.0
        else:
            gx, gy = self.toward

            def ed(x, y):
                return math.hypot(x - gx, y - gy)
        e0 = ed(float(z[0]), float(z[1]))
        heap, parent = [], {}
        for v in F[t]:
            v = int(v)
            parent[v] = -1
            if not is_b[v]:
                heapq.heappush(heap, (float(e.vertex_distance(self.div, self.y, v)[0]),
                                      ed(V[v, 0], V[v, 1]), v))
                self.evaluated += 1
        while heap:
            dv, ev, v = heapq.heappop(heap)
            if self.toward is not None and dv == d0 and ev < e0:
                return "plateau"
            if dv < d0 or v in goals:
                chain = [v]
                while parent[chain[-1]] >= 0:
                    chain.append(parent[chain[-1]])
                return np.asarray(chain[::-1], dtype=np.int64)
            if self.evaluated - spent >= self.budget:
                return "escape-limit"
            nb = [int(u) for u in e.neighbours(v) if int(u) not in parent]
            if nb:
                dn = e.vertex_distance(self.div, self.y, nb)
                self.evaluated += len(nb)
                for u, du in zip(nb, dn):
                    parent[u] = v
                    if not is_b[u] and np.isfinite(du):
                        heapq.heappush(heap, (float(du), ed(V[u, 0], V[u, 1]), u))
        return None

    def vertex_step(self, v):
        """Leave vertex v into the triangle whose own descent direction points into it, or
        along the steepest descending edge."""
        F, G = self.F, self.G
        phi = self.Phi[v]
        c = self.coef(phi)
        best, best_norm = -1, 0.0
        for t in self.vt_idx[self.vt_ptr[v]:self.vt_ptr[v + 1]]:
            g = self._gradient(self._gradient_rows(t), c)
            corner = int(np.flatnonzero(F[t] == v)[0])
            rates = [_dot2(G[t][(corner + k) % 3], -g) for k in (1, 2)]
            gn = float(np.hypot(g[0], g[1]))
            if rates[0] > 0 and rates[1] > 0 and gn > best_norm:
                best, best_norm = int(t), gn
        if best >= 0:
            return ("tri", best, self.V[v].copy())
        nb = self.e.neighbours(v)
        d = self.V[nb] - self.V[v]
        lengths = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        D = _ordered_sum(((self.Phi[nb] - phi) / lengths[:, None]) * c)
        j = int(np.argmin(D))
        if D[j] < 0:
            return ("edge", int(v), int(nb[j]), self.V[v].copy())
        return ("stuck", "vertex-minimum")


def _mix_corners(w, P):
    """``w @ P`` for three weights and rows, summed in corner order."""
    return w[0] * P[0] + w[1] * P[1] + w[2] * P[2]


def _ordered_sum(X):
    """Sums along the last axis in index order (``np.add.accumulate``'s last column), which
    a plain loop repeats bit for bit; ``np.sum`` adds pairwise."""
    return np.add.accumulate(X, axis=-1)[..., -1]


def _dot2(a, b) -> float:
    """``a @ b`` of two 2-vectors, in Python floats (no fused multiply-add)."""
    return float(a[0]) * float(b[0]) + float(a[1]) * float(b[1])


def _corner_opposite(tri, a, b) -> int:
    for i in range(3):
        if tri[i] != a and tri[i] != b:
            return i
    raise AssertionError("edge not in triangle")


def _dedupe(P):
    keep = np.r_[True, np.any(np.abs(np.diff(P, axis=0)) > 0, axis=1)]
    return P[keep]


# --------------------------------------------------------------------------- descent kernel
#
# The compiled twin of :meth:`MeshDescent.route_descent_reference` (:class:`_Tracer`): the same
# moves, decisions and counts in the same floating-point operations, so the same bits
# (elementwise IEEE operations, dot products summed in index order, divergence values in
# numpy's pairwise order), except where the module docstring says.
# States are (kind, i, j, x, y): _TRI (triangle i, at (x, y)), _EDGE (on edge ij at (x, y)),
# _VERTEX (vertex i, at it) and _STUCK (reason i).

_TRI, _EDGE, _VERTEX, _STUCK = 0, 1, 2, 3
#: The kernel's integer code of each built-in divergence (a custom f takes the plain twin).
KERNEL_CODES = {"kl": 0, "rkl": 1, "hellinger": 2, "chi2": 3, "l2": 4}
#: Why a trace ended before the goal, by its code in the kernel (0: it did not).
_REASONS = ("", "max-steps", "zero-gradient", "triangle-minimum", "edge-minimum",
            "vertex-minimum", "plateau", "cycle", "escape-limit")
_PLATEAU, _CYCLE, _LIMIT = 6, 7, 8


def escape_budget(n_vertices: int) -> int:
    """Evaluations an escape's search may spend before it gives up (module docstring,
    *stalls*): ``20 sqrt(k)``, 8,944 at k = 200,000.

    Measured with the plain twin, 30 routes on a 256 x 256 grid with 30 % of its cells
    blocked (k = 194k): 166 escapes that found a lower vertex took 8.5 evaluations at the
    median, 319 at the 90th percentile, 6,956 at the 99th and 13,510 at most; the two that
    found none searched 161,554 (the whole basin, 0.3 s; 1-cell passages cut the interior
    vertices into 770 components).  On the office at k = 204k: 42 escapes, 1,281 at most.
    """
    return int(20 * math.sqrt(n_vertices))
#: Moves in a row that stay within the mesh's tolerance of one point before the trace counts
#: as stalled in a cycle (module docstring, *cycles*).
_STILL = 12
#: Moves in a row that stay within :func:`crawl_reach` of one point before the trace counts
#: as stalled in a cycle among several points (module docstring, *cycles*).
_CRAWL = 200
#: Cycle stalls a trace may escape from before the mesh walk finishes the route.
_CYCLES = 8
#: Moves between the checks that d_f has gone down since the last one (module docstring,
#: *progress*).
_PROGRESS = 500


def crawl_reach(mesh) -> float:
    """Half the mesh's spacing (its tolerance if that is larger): the reach of the wide
    cycles rule (module docstring, *cycles*)."""
    return max(float(mesh.tolerance), 0.5 * float(mesh.info.get("spacing") or 0.0))


@njit
def _held(x, y, ax, ay, reach, count):
    """One move of a cycles rule (module docstring, *cycles*) to (x, y): (moves in a row
    within reach of the anchor, the anchor); both twins call it."""
    if abs(x - ax) <= reach and abs(y - ay) <= reach:
        return count + 1, ax, ay
    return 0, x, y


# Rows of the kernel's (n,) scratch: the point's coordinates, the search direction, a trial
# point, coefficients, the two rows of grad phi; the same four for a neighbour's test (written
# by `enters` only, see `memo`); two work rows of the triangle minimum and the escape.
_PHI, _R, _TRIAL, _C, _GX, _GY, _NPHI, _NC, _NGX, _NGY, _W1, _W2, _ROWS = range(13)
# Counters: evaluated, edge steps, line searches, in-triangle turns in a row.
_EVAL, _EDGES, _SEARCHES, _TURNS = range(4)


@njit
def _floored(x, floor):
    """``np.maximum(x, floor)`` (NaN stays NaN)."""
    return x if x >= floor or x != x else floor


@njit
def _argmin3(a0, a1, a2):
    """``np.argmin`` of three values: the first least, or the first NaN."""
    if a0 != a0:
        return 0
    i, m = 0, a0
    if a1 != a1:
        return 1
    if a1 < m:
        i, m = 1, a1
    if a2 != a2:
        return 2
    if a2 < m:
        i = 2
    return i


@njit
def _block_sum(a, n):
    """numpy's sum of ``a[:n]``, ``n <= 128``: eight accumulators over blocks of eight, then
    the rest in order (fewer than 8 values: in order from 0)."""
    if n < 8:
        s = 0.0
        for i in range(n):
            s += a[i]
        return s
    r0, r1, r2, r3, r4, r5, r6, r7 = a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]
    m = n - (n & 7)
    for i in range(8, m, 8):
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for i in range(m, n):
        s += a[i]
    return s


@njit
def _long_sum(a, n):
    """numpy's pairwise sum of ``a[:n]``, ``n > 128``: halves in multiples of 8, summed
    left + right, down to blocks of at most 128.

    Strategy: the recursion runs on an explicit stack of (start, size, stage) frames, since
    numba's on-disk cache crashes on recursive functions (measured: a segfault on load)."""
    lo = np.empty(64, np.int64)
    size = np.empty(64, np.int64)
    stage = np.zeros(64, np.int64)  # 0: new, 1: left half pending, 2: right half pending
    left = np.empty(64)
    top = 0
    lo[0], size[0] = 0, n
    while True:
        if size[top] > 128 and stage[top] == 0:
            half = size[top] // 2
            half -= half % 8
            stage[top] = 1
            top += 1
            lo[top], size[top], stage[top] = lo[top - 1], half, 0
            continue
        v = _block_sum(a[lo[top]:], size[top])
        top -= 1
        while top >= 0 and stage[top] == 2:
            v = left[top] + v
            top -= 1
        if top < 0:
            return v
        left[top], stage[top] = v, 2
        half = size[top] // 2
        half -= half % 8
        top += 1
        lo[top], size[top], stage[top] = lo[top - 1] + half, size[top - 1] - half, 0


@njit
def _pairwise_sum(a, n):
    """``np.sum(a[:n])`` bit for bit (numpy's pairwise summation)."""
    if n <= 128:
        return _block_sum(a, n)
    return _long_sum(a, n)


@njit
def _barycentric(V, F, t, zx, zy):
    """:func:`divroute.mesh.barycentric_point` of (zx, zy) in triangle t, the same
    operations."""
    ax, ay = V[F[t, 0], 0], V[F[t, 0], 1]
    bx, by = V[F[t, 1], 0], V[F[t, 1], 1]
    cx, cy = V[F[t, 2], 0], V[F[t, 2], 1]
    det = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
    l1 = ((zx - ax) * (cy - ay) - (cx - ax) * (zy - ay)) / det
    l2 = ((bx - ax) * (zy - ay) - (zx - ax) * (by - ay)) / det
    return 1.0 - l1 - l2, l1, l2


@njit
def _onto_triangle(V, F, t, px, py):
    """:meth:`divroute.mesh.Mesh.onto_triangle`."""
    w0, w1, w2 = _barycentric(V, F, t, px, py)
    if min(w0, w1, w2) >= 0.0:
        return px, py
    w0, w1, w2 = max(w0, 0.0), max(w1, 0.0), max(w2, 0.0)
    s = w0 + w1 + w2
    w0, w1, w2 = w0 / s, w1 / s, w2 / s
    a, b, c = F[t, 0], F[t, 1], F[t, 2]
    return (w0 * V[a, 0] + w1 * V[b, 0] + w2 * V[c, 0],
            w0 * V[a, 1] + w1 * V[b, 1] + w2 * V[c, 1])


@njit
def _inside(mesh, t, px, py, qx, qy, tol):
    """:func:`divroute.walk.segment_inside` of pq from triangle t."""
    ok, _, _, _ = _segment_walk(mesh[0], mesh[1], mesh[3], mesh[4], mesh[5], t, px, py, qx,
                                qy, tol, False)
    return ok


@njit
def _in(values, x):
    for u in values:
        if u == x:
            return True
    return False


@njit
def _trace_kernel(mesh, fld, start, goal, start_tri, goal_tri, tol, limits, seen, parent,
                  epoch):
    """The continuous descent of :meth:`MeshDescent.route_descent_reference` up to its
    fallback: (points, counters, last triangle, reason code, epoch).  Counters: evaluated,
    edge steps, line searches, escapes, reached.

    ``mesh`` is (V, F, barycentric gradients, nbr, vt_ptr, vt_idx, indptr, indices,
    is_boundary), ``fld`` (Phi, divergence code, target y, l2 weights, f(0), f*(0)),
    ``limits`` (max_steps, an escape's budget, the wide cycles rule's reach and moves, the
    cycle stalls allowed, the progress rule's moves: arguments rather than module constants,
    which numba would freeze at compilation); the escapes' best-first searches mark
    ``seen`` / ``parent`` with epochs after ``epoch``.

    Strategy: every move is an inner function, which numba inlines.  A call to a separate
    jitted function increments and decrements the reference count of each array it is given
    (atomic operations): with the moves as module functions taking the array tuples, a route
    on the office at k = 200k took twice as long (1.7 ms against 0.85 ms median, measured).
    """
    V, F, G, nbr, vt_ptr, vt_idx, indptr, indices, is_b = mesh
    Phi, code, y, wl2, f0, fstar0 = fld
    max_steps, budget, reach, crawl_moves, max_cycles, progress_moves = limits
    n = Phi.shape[1]
    S = np.empty((_ROWS, n))
    # The latest `enters` (triangle, z, gradient): a triangle step from that very point takes
    # its coordinates and gradient from there (the same values, still counted).
    memo = np.full(5, -1.0)
    cnt = np.zeros(4, np.int64)
    halt = np.zeros(1, np.int64)  # why an escape found nothing: 0, _PLATEAU or _LIMIT

    def dot(a, b):
        """:func:`_ordered_sum` of ``a * b``, the reference's form of ``a @ b``."""
        s = a[0] * b[0]
        for j in range(1, n):
            s += a[j] * b[j]
        return s

    def mix(t, l0, l1, l2, out):
        """``_mix_corners(lam, Phi[F[t]])``: the coordinates at weights lam in triangle t."""
        a, b, c = F[t, 0], F[t, 1], F[t, 2]
        for j in range(n):
            out[j] = l0 * Phi[a, j] + l1 * Phi[b, j] + l2 * Phi[c, j]

    def grad_rows(t, gx, gy):
        """:meth:`_Tracer._gradient_rows`: the gradients of the coordinates in triangle t."""
        a, b, c = F[t, 0], F[t, 1], F[t, 2]
        for j in range(n):
            gx[j] = G[t, 0, 0] * Phi[a, j] + G[t, 1, 0] * Phi[b, j] + G[t, 2, 0] * Phi[c, j]
            gy[j] = G[t, 0, 1] * Phi[a, j] + G[t, 1, 1] * Phi[b, j] + G[t, 2, 1] * Phi[c, j]

    def coefficients(phi, out):
        """:meth:`MeshDescent._coefficients` (not counted here)."""
        if code == 4:
            for j in range(n):
                out[j] = 2.0 * (phi[j] - y[j]) / wl2[j]
        elif code == 0:
            for j in range(n):
                out[j] = -1.0 / (_floored(phi[j], 1e-300) / y[j])
        elif code == 1:
            for j in range(n):
                out[j] = math.log(_floored(phi[j], 1e-300) / y[j]) + 1.0
        elif code == 2:
            for j in range(n):
                out[j] = -1.0 / math.sqrt(_floored(phi[j], 1e-300) / y[j])
        else:
            for j in range(n):
                out[j] = 2.0 * (_floored(phi[j], 1e-300) / y[j])

    def slope(phi, r):
        """:meth:`_Tracer.slope`: the derivative of d_f along r at phi (one evaluation)."""
        cnt[_EVAL] += 1
        coefficients(phi, S[_C])
        return dot(S[_C], r)

    def value(phi, tmp):
        """:meth:`_Tracer.value`: ``d_f(y, .)`` at coordinates phi (one evaluation)."""
        cnt[_EVAL] += 1
        for j in range(n):
            if code == 4:
                e = phi[j] - y[j]
                tmp[j] = e * e / wl2[j]
            else:
                x = _floored(phi[j], 1e-300) / y[j]
                if code == 0:
                    f = -math.log(x)
                elif code == 1:
                    f = x * math.log(x)
                elif code == 2:
                    f = 2.0 * (1.0 - math.sqrt(x))
                else:
                    f = x * x - 1.0
                tmp[j] = y[j] * f
        return _pairwise_sum(tmp, n)

    def vertex_distance(v, tmp):
        """:meth:`MeshDescent.vertex_distance` of vertex v: formula (4) with the zero
        conventions of :mod:`divroute.divergence` (not counted here)."""
        for j in range(n):
            yj, zj = y[j], Phi[v, j]
            if code == 4:
                e = zj - yj
                tmp[j] = e * e / wl2[j]
            elif yj > 0.0 and zj > 0.0:
                x = zj / yj
                if code == 0:
                    tmp[j] = yj * -math.log(x)
                elif code == 1:
                    tmp[j] = yj * (x * math.log(x))
                elif code == 2:
                    tmp[j] = yj * (2.0 * (1.0 - math.sqrt(x)))
                else:
                    tmp[j] = zj * x - yj
            elif zj == 0.0 and yj > 0.0:
                tmp[j] = yj * f0 if math.isfinite(f0) else np.inf
            elif yj == 0.0 and zj > 0.0:
                tmp[j] = zj * fstar0 if math.isfinite(fstar0) else np.inf
            else:
                tmp[j] = 0.0
        return _pairwise_sum(tmp, n)

    def search(phi0, r, s_max):
        """:meth:`_Tracer._search`: the minimiser of the convex ``s -> d(phi0 + s r)`` on
        [0, s_max] by bisection of the derivative."""
        cnt[_SEARCHES] += 1
        trial = S[_TRIAL]
        lo, hi = 0.0, s_max
        for _ in range(48):
            mid = 0.5 * (lo + hi)
            for j in range(n):
                trial[j] = phi0[j] + mid * r[j]
            if slope(trial, r) < 0:
                lo = mid
            else:
                hi = mid
            if hi - lo <= 1e-12 * s_max:
                break
        return lo

    def opposite(t, a, b):
        """:func:`_corner_opposite`: the corner of triangle t that is neither a nor b."""
        for i in range(3):
            if F[t, i] != a and F[t, i] != b:
                return i
        return -1

    def enters(t, zx, zy, back):
        """:meth:`_Tracer._enters`: whether triangle t's descent direction at z points into
        t across the edge opposite its corner ``back`` (the gradient kept in ``memo``)."""
        phi, c, gx, gy = S[_NPHI], S[_NC], S[_NGX], S[_NGY]
        l0, l1, l2 = _barycentric(V, F, t, zx, zy)
        mix(t, l0, l1, l2, phi)
        grad_rows(t, gx, gy)
        cnt[_EVAL] += 1
        coefficients(phi, c)
        g0, g1 = dot(gx, c), dot(gy, c)
        memo[0], memo[1], memo[2], memo[3], memo[4] = t, zx, zy, g0, g1
        return G[t, back, 0] * -g0 + G[t, back, 1] * -g1 > 0

    def triangle_minimum(t, phi):
        """:meth:`_Tracer._triangle_minimum`: slide to the least point of triangle t's
        edges when it is below d_f at phi, else stuck."""
        r, trial = S[_R], S[_W1]
        best_d = value(phi, S[_W2])
        ba, bb, bx, by = np.int64(-1), np.int64(-1), 0.0, 0.0
        for i in range(3):
            a, b = F[t, (i + 1) % 3], F[t, (i + 2) % 3]
            ex, ey = V[b, 0] - V[a, 0], V[b, 1] - V[a, 1]
            L = math.hypot(ex, ey)
            for j in range(n):
                r[j] = (Phi[b, j] - Phi[a, j]) / L
            s = search(Phi[a], r, L)
            for j in range(n):
                trial[j] = Phi[a, j] + s * r[j]
            d = value(trial, S[_W2])
            if d < best_d:
                w = s / L
                ba, bb, bx, by, best_d = a, b, V[a, 0] + w * ex, V[a, 1] + w * ey, d
        cnt[_TURNS] = 0
        if ba < 0:
            return _STUCK, np.int64(3), np.int64(-1), 0.0, 0.0
        return _EDGE, ba, bb, bx, by

    def triangle_step(t, zx, zy):
        """:meth:`_Tracer.triangle_step` from z in triangle t."""
        phi, r, trial, c, gx, gy = S[_PHI], S[_R], S[_TRIAL], S[_C], S[_GX], S[_GY]
        l0, l1, l2 = _barycentric(V, F, t, zx, zy)
        cnt[_EVAL] += 1
        if memo[0] == t and memo[1] == zx and memo[2] == zy:
            # Entered by `enters` at this very point: its coordinates and gradient.
            phi[:] = S[_NPHI]
            gx[:] = S[_NGX]
            gy[:] = S[_NGY]
            g0, g1 = memo[3], memo[4]
        else:
            mix(t, l0, l1, l2, phi)
            grad_rows(t, gx, gy)
            coefficients(phi, c)
            g0, g1 = dot(gx, c), dot(gy, c)
        gn = math.hypot(g0, g1)
        if not (math.isfinite(gn) and gn > 0):
            return _STUCK, np.int64(2), np.int64(-1), zx, zy
        dx, dy = -g0 / gn, -g1 / gn
        s0 = s1 = s2 = np.inf
        rate = G[t, 0, 0] * dx + G[t, 0, 1] * dy
        if rate < 0:
            s0 = -l0 / rate
        rate = G[t, 1, 0] * dx + G[t, 1, 1] * dy
        if rate < 0:
            s1 = -l1 / rate
        rate = G[t, 2, 0] * dx + G[t, 2, 1] * dy
        if rate < 0:
            s2 = -l2 / rate
        i = _argmin3(s0, s1, s2)
        s = s0 if i == 0 else (s1 if i == 1 else s2)
        for j in range(n):
            r[j] = gx[j] * dx + gy[j] * dy
            trial[j] = _floored(phi[j] + s * r[j], 0.0)
        if slope(trial, r) < 0:
            nx, ny = zx + s * dx, zy + s * dy
            cnt[_TURNS] = 0
            m0, m1, m2 = _barycentric(V, F, t, nx, ny)
            for k, m in ((0, m0), (1, m1), (2, m2)):
                if m > 1 - 1e-9:
                    v = F[t, k]
                    return _VERTEX, v, np.int64(-1), V[v, 0], V[v, 1]
            a, b = F[t, (i + 1) % 3], F[t, (i + 2) % 3]
            nb = nbr[t, i]
            if nb >= 0 and enters(nb, nx, ny, opposite(nb, a, b)):
                return _TRI, nb, np.int64(-1), nx, ny
            return _EDGE, a, b, nx, ny  # a valley along ab, or the domain's boundary
        # The minimum along the ray is inside the triangle: stop there, turn, go on.
        cnt[_TURNS] += 1
        if cnt[_TURNS] > 6:
            return triangle_minimum(t, phi)
        s_star = search(phi, r, s)
        nx, ny = zx + s_star * dx, zy + s_star * dy
        m0, m1, m2 = _barycentric(V, F, t, nx, ny)
        i = _argmin3(m0, m1, m2)
        if (m0 if i == 0 else (m1 if i == 1 else m2)) < 1e-4:
            # Converging onto an edge (a valley): slide along it instead of zig-zagging.
            a, b = F[t, (i + 1) % 3], F[t, (i + 2) % 3]
            ex, ey = V[b, 0] - V[a, 0], V[b, 1] - V[a, 1]
            u = ((nx - V[a, 0]) * ex + (ny - V[a, 1]) * ey) / (ex * ex + ey * ey)
            u = min(max(u, 0.0), 1.0) if u == u else u
            return _EDGE, a, b, V[a, 0] + u * ex, V[a, 1] + u * ey
        return _TRI, t, np.int64(-1), nx, ny

    def edge_triangle(a, b, k):
        """The k-th (in increasing order) triangle holding edge ab, or -1."""
        for p in range(vt_ptr[a], vt_ptr[a + 1]):
            t = vt_idx[p]
            for q in range(vt_ptr[b], vt_ptr[b + 1]):
                if vt_idx[q] == t:
                    if k == 0:
                        return t
                    k -= 1
                    break
        return np.int64(-1)

    def edge_step(a, b, zx, zy):
        """:meth:`_Tracer.edge_step`: slide along edge ab from z, downhill."""
        phi, r, trial = S[_PHI], S[_R], S[_TRIAL]
        cnt[_EDGES] += 1
        ex, ey = V[b, 0] - V[a, 0], V[b, 1] - V[a, 1]
        L = math.hypot(ex, ey)
        u = ((zx - V[a, 0]) * ex + (zy - V[a, 1]) * ey) / (L * L)
        u = min(max(u, 0.0), 1.0) if u == u else u
        for j in range(n):
            phi[j] = (1 - u) * Phi[a, j] + u * Phi[b, j]
            r[j] = (Phi[b, j] - Phi[a, j]) / L
        D = slope(phi, r)
        if D < 0:
            end, s_max, dx, dy = b, (1 - u) * L, ex / L, ey / L
        elif D > 0:
            end, s_max, dx, dy = a, u * L, -ex / L, -ey / L
            for j in range(n):
                r[j] = -r[j]
        else:
            return _STUCK, np.int64(4), np.int64(-1), zx, zy
        if s_max <= 0:
            return _VERTEX, end, np.int64(-1), V[end, 0], V[end, 1]
        for j in range(n):
            trial[j] = _floored(phi[j] + s_max * r[j], 0.0)
        if slope(trial, r) < 0:
            return _VERTEX, end, np.int64(-1), V[end, 0], V[end, 1]
        s_star = search(phi, r, s_max)
        nx, ny = zx + s_star * dx, zy + s_star * dy
        for k in range(2):
            t = edge_triangle(a, b, k)
            if t < 0:
                break
            if enters(t, nx, ny, opposite(t, a, b)):
                return _TRI, t, np.int64(-1), nx, ny
        return _STUCK, np.int64(4), np.int64(-1), zx, zy

    def vertex_step(v):
        """:meth:`_Tracer.vertex_step`: leave vertex v into a triangle or along an edge."""
        c, gx, gy = S[_C], S[_GX], S[_GY]
        cnt[_EVAL] += 1
        coefficients(Phi[v], c)
        best, best_norm = np.int64(-1), 0.0
        for p in range(vt_ptr[v], vt_ptr[v + 1]):
            t = vt_idx[p]
            grad_rows(t, gx, gy)
            g0, g1 = dot(gx, c), dot(gy, c)
            corner = 0
            while F[t, corner] != v:
                corner += 1
            i, k = (corner + 1) % 3, (corner + 2) % 3
            rate_i = G[t, i, 0] * -g0 + G[t, i, 1] * -g1
            rate_k = G[t, k, 0] * -g0 + G[t, k, 1] * -g1
            gn = math.hypot(g0, g1)
            if rate_i > 0 and rate_k > 0 and gn > best_norm:
                best, best_norm = t, gn
        if best >= 0:
            return _TRI, best, np.int64(-1), V[v, 0], V[v, 1]
        # The steepest edge (np.argmin: the first least, or the first NaN).
        u_best, d_best = np.int64(-1), 0.0
        for p in range(indptr[v], indptr[v + 1]):
            u = indices[p]
            ex, ey = V[u, 0] - V[v, 0], V[u, 1] - V[v, 1]
            length = math.sqrt(ex * ex + ey * ey)
            D = (Phi[u, 0] - Phi[v, 0]) / length * c[0]
            for j in range(1, n):
                D += (Phi[u, j] - Phi[v, j]) / length * c[j]
            if u_best < 0 or D < d_best or (D != D and d_best == d_best):
                u_best, d_best = u, D
                if D != D:
                    break
        if d_best < 0:
            return _EDGE, v, u_best, V[v, 0], V[v, 1]
        return _STUCK, np.int64(5), np.int64(-1), V[v, 0], V[v, 1]

    def escape(zx, zy, t, epoch, corners):
        """:meth:`_Tracer.escape`: the vertices from triangle t's corners to the first
        interior vertex, in best-first order on d_f, strictly lower than d_f at z or a corner
        of the goal's triangle (empty if none, or after ``budget`` evaluations: ``halt``
        says which); the search marks ``seen`` with ``epoch``."""
        tmp = S[_W2]
        spent = cnt[_EVAL]
        l0, l1, l2 = _barycentric(V, F, t, zx, zy)
        mix(t, l0, l1, l2, S[_W1])
        d0 = value(S[_W1], tmp)
        e0 = math.hypot(zx - goal[0], zy - goal[1])
        heap = [(0.0, 0.0, np.int64(0))]
        heap.pop()
        for i in range(3):
            v = F[t, i]
            seen[v] = epoch
            parent[v] = -1
            if not is_b[v]:
                heapq.heappush(heap, (vertex_distance(v, tmp),
                                      math.hypot(V[v, 0] - goal[0], V[v, 1] - goal[1]), v))
                cnt[_EVAL] += 1
        while len(heap) > 0:
            dv, ev, v = heapq.heappop(heap)
            if dv == d0 and ev < e0:
                halt[0] = _PLATEAU  # the caller ends the trace
                return np.zeros(0, np.int64)
            if dv < d0 or _in(corners, v):
                size = 1
                u = v
                while parent[u] >= 0:
                    u = parent[u]
                    size += 1
                chain = np.empty(size, np.int64)
                u = v
                for i in range(size - 1, -1, -1):
                    chain[i] = u
                    u = parent[u]
                return chain
            if cnt[_EVAL] - spent >= budget:
                halt[0] = _LIMIT
                return np.zeros(0, np.int64)
            for p in range(indptr[v], indptr[v + 1]):
                u = indices[p]
                if seen[u] != epoch:
                    du = vertex_distance(u, tmp)
                    cnt[_EVAL] += 1
                    seen[u] = epoch
                    parent[u] = v
                    if not is_b[u] and math.isfinite(du):
                        heapq.heappush(heap, (du, math.hypot(V[u, 0] - goal[0],
                                                             V[u, 1] - goal[1]), u))
        return np.zeros(0, np.int64)

    # The goal's triangle, the triangles around its corners, and their corners.
    ox, oy = _onto_triangle(V, F, goal_tri, goal[0], goal[1])
    zone = [np.int64(0)]
    zone.pop()
    for i in range(3):
        v = F[goal_tri, i]
        for p in range(vt_ptr[v], vt_ptr[v + 1]):
            zone.append(vt_idx[p])
    ring = [np.int64(0)]
    ring.pop()
    for t in zone:
        for i in range(3):
            ring.append(F[t, i])
    corners = F[goal_tri]
    xs, ys = [start[0]], [start[1]]
    kind, i1, i2, zx, zy = _TRI, np.int64(start_tri), np.int64(-1), start[0], start[1]
    reached, reason, last_tri, escapes = False, 1, np.int64(start_tri), 0
    still, ax, ay = 0, start[0], start[1]  # the cycles rule (module docstring)
    crawl, bx, by, cycles = 0, start[0], start[1], 0
    moved, checked = 0, np.inf  # the progress rule
    for _ in range(max_steps):
        if kind == _TRI:
            last_tri = i1
            if i1 == goal_tri or (_in(zone, i1) and _inside(mesh, i1, zx, zy, ox, oy, tol)):
                reached = True
                break
            kind, i1, i2, zx, zy = triangle_step(i1, zx, zy)
        elif kind == _EDGE:
            last_tri = edge_triangle(i1, i2, 0)
            if (_in(corners, i1) or _in(corners, i2)) and _inside(mesh, last_tri, zx, zy,
                                                                 ox, oy, tol):
                reached = True
                break
            kind, i1, i2, zx, zy = edge_step(i1, i2, zx, zy)
        else:
            last_tri = vt_idx[vt_ptr[i1]]
            if _in(corners, i1) or (_in(ring, i1) and _inside(
                    mesh, last_tri, V[i1, 0], V[i1, 1], ox, oy, tol)):
                reached = True
                break
            kind, i1, i2, zx, zy = vertex_step(i1)
        if kind != _STUCK:
            still, ax, ay = _held(zx, zy, ax, ay, tol, still)
            crawl, bx, by = _held(zx, zy, bx, by, reach, crawl)
            if still > _STILL or crawl > crawl_moves:
                kind, i1 = _STUCK, np.int64(_CYCLE)
            moved += 1
            if moved >= progress_moves and kind != _STUCK:
                moved = 0
                if kind == _TRI:
                    tn = i1
                elif kind == _VERTEX:
                    tn = vt_idx[vt_ptr[i1]]
                else:
                    tn = edge_triangle(i1, i2, 0)
                l0, l1, l2 = _barycentric(V, F, tn, zx, zy)
                mix(tn, l0, l1, l2, S[_W1])
                d = value(S[_W1], S[_W2])
                if d < checked:
                    checked = d
                else:
                    kind, i1 = _STUCK, np.int64(_CYCLE)
        if kind == _STUCK:
            # A discrete critical point: escape by best-first search to a strictly lower
            # vertex, then go on.
            still = 0
            crawl = 0
            moved = 0
            checked = np.inf
            if i1 == _CYCLE:
                cycles += 1
                if cycles > max_cycles:
                    reason = i1
                    break
            epoch += 1
            halt[0] = 0
            chain = escape(xs[-1], ys[-1], last_tri, epoch, corners)
            if len(chain) == 0:
                reason = halt[0] if halt[0] else i1
                break
            escapes += 1
            for v in chain:
                xs.append(V[v, 0])
                ys.append(V[v, 1])
            v = chain[-1]
            kind, i1, i2, zx, zy = _VERTEX, v, np.int64(-1), V[v, 0], V[v, 1]
            continue
        xs.append(zx)
        ys.append(zy)
    if reached:
        reason = 0
        xs.append(goal[0])
        ys.append(goal[1])
    P = np.empty((len(xs), 2))
    for i in range(len(xs)):
        P[i, 0] = xs[i]
        P[i, 1] = ys[i]
    out = np.array([cnt[_EVAL], cnt[_EDGES], cnt[_SEARCHES], escapes, int(reached)])
    return P, out, last_tri, reason, epoch


@njit
def _interior_corners(mesh, t, ring):
    """:meth:`divroute.mesh.Mesh.interior_corners`."""
    F, indptr, indices, is_b = mesh[1], mesh[6], mesh[7], mesh[8]
    if not ring:
        count = 0
        for i in range(3):
            if not is_b[F[t, i]]:
                count += 1
        if count:
            out = np.empty(count, np.int64)
            count = 0
            for i in range(3):
                if not is_b[F[t, i]]:
                    out[count] = F[t, i]
                    count += 1
            return out
    size = 3
    for i in range(3):
        size += indptr[F[t, i] + 1] - indptr[F[t, i]]
    around = np.empty(size, np.int64)
    for i in range(3):
        around[i] = F[t, i]
    k = 3
    for i in range(3):
        for p in range(indptr[F[t, i]], indptr[F[t, i] + 1]):
            around[k] = indices[p]
            k += 1
    # Strategy: an insertion sort of these few (about 20) vertices, then the repeats and
    # boundary vertices dropped in one pass: np.unique's output, in plain loops, where
    # numba's np.unique (a generic sort), masks and slices add milliseconds to loading
    # the compiled code from the cache (measured 8 ms against 5 for this function alone).
    for i in range(1, size):
        v = around[i]
        j = i - 1
        while j >= 0 and around[j] > v:
            around[j + 1] = around[j]
            j -= 1
        around[j + 1] = v
    count = 0
    last = -1
    for i in range(size):
        v = around[i]
        if v != last:
            last = v
            if not is_b[v]:
                around[count] = v
                count += 1
    if count == 0:  # no interior vertex around: the corners themselves
        for i in range(3):
            around[i] = F[t, i]
        count = 3
    out = np.empty(count, np.int64)
    for i in range(count):
        out[i] = around[i]
    return out


@njit
def _leg_corner(mesh, v, t, px, py, tol):
    """:meth:`MeshDescent._final_leg`: -1 when the leg from vertex v to the point (in
    triangle t) is straight, else the corner of t it goes through."""
    V, F, indptr, indices = mesh[0], mesh[1], mesh[6], mesh[7]
    ox, oy = _onto_triangle(V, F, t, px, py)
    if _inside(mesh, t, ox, oy, V[v, 0], V[v, 1], tol):
        return -1
    best, best_d = F[t, 0], np.inf
    found = False
    for i in range(3):
        c = F[t, i]
        linked = c == v
        for p in range(indptr[v], indptr[v + 1]):
            if indices[p] == c:
                linked = True
        if linked:
            ex, ey = V[c, 0] - V[v, 0], V[c, 1] - V[v, 1]
            d = math.sqrt(ex * ex + ey * ey)
            if not found or d < best_d:
                best, best_d, found = c, d, True
    return best


#: The barycentric gradients' slot of a walk's mesh tuple before the descent made them.
_NO_GRADIENTS = np.zeros((0, 3, 2))


@njit
def _walk_route_taut(mesh, walk_field, zx, zy, start_tri, goal, goal_tri, tol, dist, stamp,
                     seen, parent, qid, epoch, K):
    """:func:`_walk_route`, then its path pulled taut through the navmesh in the same call
    (:func:`divroute.taut._pull_route`, K its arrays): _walk_route's results, then whether
    the pull went through, the taut points and their length (the caller pulls where it did
    not)."""
    P, verts, counters, reached, length, epoch = _walk_route(
        mesh, walk_field, zx, zy, start_tri, goal, goal_tri, tol, dist, stamp, seen, parent,
        qid, epoch)
    if not reached:
        return P, verts, counters, reached, length, epoch, False, P, length
    ok, T, taut_length = _pull_route(K, P)
    return P, verts, counters, reached, length, epoch, ok, T, taut_length


@njit
def _walk_route(mesh, walk_field, zx, zy, start_tri, goal, goal_tri, tol, dist, stamp, seen,
                parent, qid, epoch):
    """The greedy mesh walk from point z in triangle ``start_tri`` to the goal's triangle,
    with the legs from z and to the goal: :meth:`MeshDescent.route_mesh` (z the start), and
    the last resort of the descent (z where the trace stopped).  Returns (points from z to
    the goal, the walk's vertices, its counters (evaluated, stuck, escape-visited), reached,
    the points' length, epoch).  Plain loops, no slices: each kind of array operation adds
    to the time the compiled code takes to load from the cache."""
    V = mesh[0]
    T, row, has_row, a, w = walk_field
    starts = _interior_corners(mesh, start_tri, False)
    goals = _interior_corners(mesh, goal_tri, True)
    verts, counters, epoch = _walk_kernel(mesh[6], mesh[7], T, row, has_row, a, w, starts,
                                          goals, dist, stamp, seen, parent, qid, epoch, V,
                                          goal[0], goal[1])
    lead = _leg_corner(mesh, verts[0], start_tri, zx, zy, tol)
    tail = _leg_corner(mesh, verts[-1], goal_tri, goal[0], goal[1], tol)
    m = len(verts) + 2 + (lead >= 0) + (tail >= 0)
    P = np.empty((m, 2))
    P[0, 0], P[0, 1] = zx, zy
    k = 1
    if lead >= 0:
        P[k, 0], P[k, 1] = V[lead, 0], V[lead, 1]
        k += 1
    for v in verts:
        P[k, 0], P[k, 1] = V[v, 0], V[v, 1]
        k += 1
    if tail >= 0:
        P[k, 0], P[k, 1] = V[tail, 0], V[tail, 1]
        k += 1
    P[k, 0], P[k, 1] = goal[0], goal[1]
    return P, verts, counters, _in(goals, verts[-1]), _length(P), epoch
