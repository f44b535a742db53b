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

Continuous descent (``method="descent"``)
    Coordinates are linear in each triangle, so ``grad phi_j`` is constant there and
    ``grad d_f(y, z) = sum_j f'(phi_j(z) / y_j) grad phi_j`` is exact by the chain rule.  The
    path follows ``-grad d_f`` straight across a triangle to its exit edge (the gradient is
    re-evaluated at every entry), and is finished with a straight segment once it is in the
    goal's triangle or a triangle sharing a vertex with it (when that segment stays inside).
    Special cases, each a documented rule:

    * *valley along an edge*: when the direction in the next triangle points straight back,
      the path slides along the shared edge to the vertex downhill;
    * *domain boundary*: the path never leaves the mesh; a direction pointing out through a
      boundary edge is projected onto that edge;
    * *vertices*: leaving a vertex, the path enters the incident triangle whose own descent
      direction points into it; if none does, it steps along the edge to the lowest neighbour;
    * *saddles* (multiply-connected domains; the gradient vanishes there): where the descent
      stalls (the gradient is below 1e-12 of its typical size, or ``d_f`` fails to decrease
      over a triangle), it takes one greedy step along a mesh edge to the lowest neighbouring
      vertex, which leaves the saddle's stable curve, and resumes;
    * as a last resort, after ``max_steps`` or a non-decreasing run, it finishes with the
      greedy mesh walk; ``stuck`` counts these fallbacks.

Whether a straight leg (to or from a query point) "stays inside" is decided by walking it
through the mesh (:func:`divroute.walk.segment_inside`, the closed meshed domain to 1e-9 of
its diagonal), never by a shared geometry, so one engine serves many threads, each with its
own :class:`divroute.query.Workspace`.
"""

from __future__ import annotations

import heapq
import threading

import numpy as np
from numpy.typing import NDArray

from ._jit import njit_dot
from .divergence import Divergence, affine_transform, affine_weights, naive_distance
from .errors import NoPathError
from .mesh import barycentric_point as _bary
from .path import PathResult, polyline_length
from .query import Query, Workspace
from .walk import segment_inside

# --------------------------------------------------------------------------- greedy walk

@njit_dot
def _walk_kernel(indptr, indices, T, row, has_row, a, w, starts, goals, dist, stamp, seen,
                 parent, qid, epoch0):
    counters = np.zeros(3, np.int64)  # evaluated, stuck, escape-visited
    n = T.shape[1]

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

    def is_goal(v):
        for g in goals:
            if g == v:
                return True
        return False

    cur = starts[0]
    dcur = np.inf
    for s0 in starts:  # start at the lowest of the candidate vertices
        ds = ev(s0)
        if ds < dcur:
            cur = s0
            dcur = ds
    path = [cur]
    epoch = epoch0
    while not is_goal(cur):
        best = -1
        dbest = dcur
        for p in range(indptr[cur], indptr[cur + 1]):
            u = indices[p]
            du = ev(u)
            if du < dbest:
                dbest = du
                best = u
        if best >= 0:
            cur = best
            dcur = dbest
            path.append(cur)
            continue
        # Stuck: best-first search from cur for a strictly lower vertex or a goal vertex.
        counters[1] += 1
        epoch += 1
        seen[cur] = epoch
        parent[cur] = -1
        heap = [(0.0, cur)]
        heap.pop()
        for p in range(indptr[cur], indptr[cur + 1]):
            u = indices[p]
            seen[u] = epoch
            parent[u] = cur
            # Boundary vertices (d = inf) are searched through too, last: across a corridor
            # one triangle wide, interior vertices are joined only through them.
            heapq.heappush(heap, (ev(u), u))
        found = -1
        while len(heap) > 0:
            d, v = heapq.heappop(heap)
            counters[2] += 1
            if d < dcur or is_goal(v):
                found = v
                break
            for p in range(indptr[v], indptr[v + 1]):
                u = indices[p]
                if seen[u] != epoch:
                    seen[u] = epoch
                    parent[u] = v
                    heapq.heappush(heap, (ev(u), u))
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
    out = np.empty(len(path), np.int64)
    for i in range(len(path)):
        out[i] = path[i]
    return out, counters, epoch


def greedy_walk_reference(neighbours, distance, starts, goals) -> tuple[list[int], int, int]:
    """Plain-Python twin of the greedy walk, for any ``distance(v) -> float`` (float64).

    The walk starts at the lowest of the candidate vertices ``starts``.  Returns the visited
    vertices, the number of distinct vertices evaluated, and the number of escapes.  Used for
    a generic f and as the tests' reference.
    """
    goals = set(int(g) for g in goals)
    cache: dict[int, float] = {}

    def d(v):
        if v not in cache:
            val = float(distance(v))
            cache[v] = np.inf if np.isnan(val) else val
        return cache[v]

    starts = [int(v) for v in starts]
    cur = min(starts, key=d)
    dcur = d(cur)
    path = [cur]
    stuck = 0
    while cur not in goals:
        best, dbest = -1, dcur
        for u in neighbours(cur):
            du = d(u)
            if du < dbest:
                best, dbest = u, du
        if best >= 0:
            cur, dcur = best, dbest
            path.append(cur)
            continue
        stuck += 1
        parent = {cur: -1}
        heap = []
        for u in neighbours(cur):
            parent[u] = cur
            heapq.heappush(heap, (d(u), u))
        found = -1
        while heap:
            dv, v = heapq.heappop(heap)
            if dv < dcur or v in goals:
                found = v
                break
            for u in neighbours(v):
                if u not in parent:
                    parent[u] = v
                    heapq.heappush(heap, (d(u), u))
        if found < 0:
            break
        chain = [found]
        while parent[chain[-1]] != cur:
            chain.append(parent[chain[-1]])
        path.extend(reversed(chain))
        cur, dcur = found, d(found)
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
        T = mesh.topology
        self.indptr = T.indptr
        self.indices = T.indices
        self._init_cache()

    def _init_cache(self) -> None:
        self._transforms: dict[str, tuple] = {}
        self._lock = threading.Lock()

    def __getstate__(self) -> dict:
        """Without the transform cache and its lock (rebuilt on demand)."""
        return {k: v for k, v in self.__dict__.items() if k not in ("_transforms", "_lock")}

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
    def walk(self, div: Divergence, y: NDArray[np.float64], starts, goals, ws: Workspace
             ) -> tuple:
        """Greedy walk from the lowest of the vertices ``starts`` to any of ``goals``:
        (vertices, evaluated, stuck).  The evaluated vertices are stamped in ``ws`` under
        this engine's name."""
        goals = np.asarray(goals, dtype=np.int64)
        starts = np.atleast_1d(np.asarray(starts, dtype=np.int64))
        if not len(starts):  # the kernel would read starts[0] out of bounds (a segfault)
            raise NoPathError("the greedy walk has no start vertex")
        qid = ws.new_query(self.engine_name)
        if div.transform is None or np.any(y <= 0):
            def distance(v):
                ws.stamp[v] = qid
                return self.vertex_distance(div, y, v)[0]

            path, ev, stuck = greedy_walk_reference(
                lambda v: self.neighbours(v).tolist(), distance, starts, goals)
            return np.asarray(path, np.int64), ev, stuck
        T, row = self.transform(div)
        a, w = affine_weights(div, y, self.segment_lengths)
        has_row = row is not None
        r = row if has_row else np.zeros(1)
        path, counters, ws.epoch = _walk_kernel(
            self.indptr, self.indices, T, r, has_row, float(a), np.ascontiguousarray(w),
            starts, goals, ws.dist, ws.stamp, ws.seen, ws.parent, qid, ws.epoch)
        return path, int(counters[0]), int(counters[1])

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

    def route_mesh(self, q: Query, ws: Workspace) -> PathResult:
        """The greedy mesh walk for query q (``seconds`` is left to the caller's clock)."""
        # The walk ends on any interior vertex of, or next to, the goal's triangle: the
        # lowest vertex near the goal need not be a corner of its triangle.
        mesh = self.mesh
        goals = mesh.interior_corners(q.goal_tri, ring=True)
        verts, evaluated, stuck = self.walk(q.divergence, q.target,
                                            mesh.interior_corners(q.start_tri), goals, ws)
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

    def route_descent(self, q: Query, ws: Workspace, *, max_steps: int | None = None
                      ) -> PathResult:
        """Continuous gradient descent for query q (rules in the module docstring;
        ``seconds`` is left to the caller's clock)."""
        div, y = q.divergence, q.target
        start_tri, goal_tri = q.start_tri, q.goal_tri
        tracer = _Tracer(self, div, y)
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
        escapes = 0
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
            if state[0] == "stuck":
                # A discrete critical point (the continuous field has none but saddles):
                # escape by best-first search to a strictly lower vertex, then go on.
                z = pts[-1]
                chain = tracer.escape(z, last_tri)
                if chain is None:
                    reason = state[1]
                    break
                escapes += 1
                pts.extend(V[chain])
                state = ("vertex", int(chain[-1]))
                continue
            pts.append(state[-1] if state[0] != "vertex" else V[state[1]])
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
            verts, ev, st = self.walk(div, y, starts, goals, ws)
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
    is an exact convex line search: ``d_f`` strictly decreases and the trace cannot cycle.
    """

    def __init__(self, engine: MeshDescent, div: Divergence, y) -> None:
        self.e = engine
        self.div = div
        self.y = y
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

    def coef(self, phi):
        self.evaluated += 1
        return self.e._coefficients(self.div, phi, self.y)

    def _search(self, phi0, r, s_max):
        """Minimiser of the convex ``s -> d(phi0 + s r)`` on [0, s_max] (derivative bisection)."""
        self.line_searches += 1
        lo, hi = 0.0, s_max
        for _ in range(48):
            mid = 0.5 * (lo + hi)
            if self.coef(phi0 + mid * r) @ r < 0:
                lo = mid
            else:
                hi = mid
            if hi - lo <= 1e-12 * s_max:
                break
        return lo

    def _enters(self, t, z, back_corner):
        """Descent direction of triangle t at z, if it points into t across the edge
        opposite ``back_corner`` (else None)."""
        Pt = self.Phi[self.F[t]]
        phi = _bary(self.V[self.F[t]], z) @ Pt
        g = (self.G[t].T @ Pt) @ self.coef(phi)
        return g if self.G[t][back_corner] @ (-g) > 0 else None

    def triangle_step(self, t, z):
        V, F, G = self.V, self.F, self.G
        Pt = self.Phi[F[t]]
        lam = _bary(V[F[t]], z)
        phi = lam @ Pt
        gphi = G[t].T @ Pt
        g = gphi @ self.coef(phi)
        gn = float(np.hypot(g[0], g[1]))
        if not (np.isfinite(gn) and gn > 0):
            return ("stuck", "zero-gradient")
        direction = -g / gn
        rate = G[t] @ direction
        with np.errstate(divide="ignore", invalid="ignore"):
            s_exit = np.where(rate < 0, -lam / rate, np.inf)
        i = int(np.argmin(s_exit))
        s = float(s_exit[i])
        r = gphi.T @ direction
        if self.coef(np.maximum(phi + s * r, 0.0)) @ r < 0:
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
            u = float(np.clip((z_new - V[a]) @ e / (e @ e), 0.0, 1.0))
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
        u = float(np.clip((z - V[a]) @ e / (L * L), 0.0, 1.0))
        phi = (1 - u) * self.Phi[a] + u * self.Phi[b]
        r = (self.Phi[b] - self.Phi[a]) / L
        D = self.coef(phi) @ r
        if D < 0:
            end, s_max, direction = b, (1 - u) * L, e / L
        elif D > 0:
            end, s_max, direction, r = a, u * L, -e / L, -r
        else:
            return ("stuck", "edge-minimum")
        if s_max <= 0:
            return ("vertex", int(end))
        if self.coef(np.maximum(phi + s_max * r, 0.0)) @ r < 0:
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

    def escape(self, z, t):
        """Vertices from triangle t's corners to the nearest (by best-first order on d_f)
        interior vertex strictly lower than d_f at z; None if there is none."""
        e, F = self.e, self.F
        is_b = e.mesh.is_boundary
        Pt = self.Phi[F[t]]
        d0 = self.value(_bary(self.V[F[t]], z) @ Pt)
        heap, parent = [], {}
        for v in F[t]:
            v = int(v)
            parent[v] = -1
            if not is_b[v]:
                heapq.heappush(heap, (float(e.vertex_distance(self.div, self.y, v)[0]), v))
                self.evaluated += 1
        while heap:
            dv, v = heapq.heappop(heap)
            if dv < d0:
                chain = [v]
                while parent[chain[-1]] >= 0:
                    chain.append(parent[chain[-1]])
                return np.asarray(chain[::-1], dtype=np.int64)
            nb = [int(u) for u in e.neighbours(v) if int(u) not in parent]
            if nb:
                dn = e.vertex_distance(self.div, self.y, nb)
                self.evaluated += len(nb)
                for u, du in zip(nb, dn):
                    parent[u] = v
                    if not is_b[u] and np.isfinite(du):
                        heapq.heappush(heap, (float(du), u))
        return None

    def vertex_step(self, v):
        """Leave vertex v into the triangle whose own descent direction points into it, or
        along the steepest descending edge."""
        F, G = self.F, self.G
        phi = self.Phi[v]
        c = self.coef(phi)
        best, best_norm = -1, 0.0
        for t in self.vt_idx[self.vt_ptr[v]:self.vt_ptr[v + 1]]:
            g = (G[t].T @ self.Phi[F[t]]) @ c
            corner = int(np.flatnonzero(F[t] == v)[0])
            rates = G[t][[(corner + 1) % 3, (corner + 2) % 3]] @ (-g)
            gn = float(np.hypot(g[0], g[1]))
            if np.all(rates > 0) and gn > best_norm:
                best, best_norm = int(t), gn
        if best >= 0:
            return ("tri", best, self.V[v].copy())
        nb = self.e.neighbours(v)
        lengths = np.linalg.norm(self.V[nb] - self.V[v], axis=1)
        D = ((self.Phi[nb] - phi) / lengths[:, None]) @ c
        j = int(np.argmin(D))
        if D[j] < 0:
            return ("edge", int(v), int(nb[j]), self.V[v].copy())
        return ("stuck", "vertex-minimum")


def _corner_opposite(tri, a, b) -> int:
    for i in range(3):
        if tri[i] != a and tri[i] != b:
            return i
    raise AssertionError("edge not in triangle")


def _dedupe(P):
    keep = np.r_[True, np.any(np.abs(np.diff(P, axis=0)) > 0, axis=1)]
    return P[keep]
