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
"""

from __future__ import annotations

import heapq
import time

import numpy as np
from numpy.typing import NDArray

from .divergence import Divergence, affine_transform, affine_weights, naive_distance
from .errors import NoPathError
from .path import PathResult, polyline_length

try:  # numba is optional: the greedy walk has a plain-Python twin.
    import numba

    _njit = numba.njit(cache=True, nogil=True)
    # Reassociation lets the length-n dot product vectorise (2-3x measured); no nnan / ninf,
    # since +inf distances and the NaN guard are meaningful here.
    _njit_dot = numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
except ImportError:  # pragma: no cover - exercised only without numba
    numba = None

    def _njit(f):
        return f

    _njit_dot = _njit


# --------------------------------------------------------------------------- greedy walk

@_njit_dot
def _eval(v, T, row, has_row, a, w, dist, stamp, qid, counters):
    if stamp[v] != qid:
        s = a
        if has_row:
            s += row[v]
        for j in range(T.shape[1]):
            s += T[v, j] * w[j]
        if s != s:  # NaN from -inf * 0: a zero coordinate where the target has none
            s = np.inf
        dist[v] = s
        stamp[v] = qid
        counters[0] += 1
    return dist[v]


@_njit
def _is_goal(v, goals):
    for g in goals:
        if g == v:
            return True
    return False


@_njit
def _walk_kernel(indptr, indices, T, row, has_row, a, w, starts, goals, dist, stamp, seen,
                 parent, qid, epoch0):
    counters = np.zeros(3, np.int64)  # evaluated, stuck, escape-visited
    cur = starts[0]
    dcur = np.inf
    for s in starts:  # start at the lowest of the candidate vertices
        ds = _eval(s, T, row, has_row, a, w, dist, stamp, qid, counters)
        if ds < dcur:
            cur = s
            dcur = ds
    path = [cur]
    epoch = epoch0
    while not _is_goal(cur, goals):
        best = -1
        dbest = dcur
        for p in range(indptr[cur], indptr[cur + 1]):
            u = indices[p]
            du = _eval(u, T, row, has_row, a, w, dist, stamp, qid, counters)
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
            du = _eval(u, T, row, has_row, a, w, dist, stamp, qid, counters)
            if du < np.inf:
                heapq.heappush(heap, (du, u))
        found = -1
        while len(heap) > 0:
            d, v = heapq.heappop(heap)
            counters[2] += 1
            if d < dcur or _is_goal(v, goals):
                found = v
                break
            for p in range(indptr[v], indptr[v + 1]):
                u = indices[p]
                if seen[u] != epoch:
                    seen[u] = epoch
                    parent[u] = v
                    du = _eval(u, T, row, has_row, a, w, dist, stamp, qid, counters)
                    if du < np.inf:
                        heapq.heappush(heap, (du, u))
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
            if d(u) < np.inf:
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
                    if d(u) < np.inf:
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

    Parameters
    ----------
    mesh : Mesh
    coordinates : (k, n) float64
    segment_lengths : (n,) for the L2 baseline
    """

    def __init__(self, mesh, coordinates: NDArray[np.float64], segment_lengths=None) -> None:
        self.mesh = mesh
        self.Phi = coordinates
        self.segment_lengths = segment_lengths
        A = mesh.adjacency
        self.indptr = A.indptr.astype(np.int64)
        self.indices = A.indices.astype(np.int64)
        k = mesh.n_vertices
        self._dist = np.empty(k)
        self._stamp = np.zeros(k, np.int64)
        self._seen = np.zeros(k, np.int64)
        self._parent = np.zeros(k, np.int64)
        self._qid = 0
        self._epoch = 0
        self._transforms: dict[str, tuple] = {}

    @property
    def nbytes(self) -> int:
        total = sum(T.nbytes + (0 if r is None else r.nbytes)
                    for T, r in self._transforms.values())
        return total + self._dist.nbytes + 3 * self._stamp.nbytes

    def transform(self, div: Divergence):
        """float64, row-major transform of the affine form (cached per divergence)."""
        if div.name not in self._transforms:
            T, row = affine_transform(div, self.Phi, self.segment_lengths)
            self._transforms[div.name] = (np.ascontiguousarray(T), row)
        return self._transforms[div.name]

    def neighbours(self, v: int) -> NDArray[np.int64]:
        return self.indices[self.indptr[v]:self.indptr[v + 1]]

    def vertex_distance(self, div: Divergence, y: NDArray[np.float64], v) -> NDArray[np.float64]:
        return naive_distance(div, y, self.Phi[np.atleast_1d(v)], self.segment_lengths)

    # -- the greedy walk -----------------------------------------------------------------
    def walk(self, div: Divergence, y: NDArray[np.float64], starts, goals) -> tuple:
        """Greedy walk from the lowest of the vertices ``starts`` to any of ``goals``:
        (vertices, evaluated, stuck)."""
        goals = np.asarray(goals, dtype=np.int64)
        starts = np.atleast_1d(np.asarray(starts, dtype=np.int64))
        if div.transform is None or np.any(y <= 0):
            path, ev, stuck = greedy_walk_reference(
                lambda v: self.neighbours(v).tolist(),
                lambda v: self.vertex_distance(div, y, v)[0], starts, goals)
            return np.asarray(path, np.int64), ev, stuck
        T, row = self.transform(div)
        a, w = affine_weights(div, y, self.segment_lengths)
        self._qid += 1
        has_row = row is not None
        r = row if has_row else np.zeros(1)
        path, counters, self._epoch = _walk_kernel(
            self.indptr, self.indices, T, r, has_row, float(a), np.ascontiguousarray(w),
            starts, goals, self._dist, self._stamp, self._seen, self._parent, self._qid,
            self._epoch)
        return path, int(counters[0]), int(counters[1])

    def _end_vertices(self, tri: int) -> NDArray[np.int64]:
        """Interior vertices of a triangle, or of its one-ring if it has none."""
        V = self.mesh.triangles[tri]
        inner = V[~self.mesh.is_boundary[V]]
        if len(inner):
            return inner
        ring = np.unique(np.concatenate([self.neighbours(v) for v in V]))
        return ring[~self.mesh.is_boundary[ring]]

    def route_mesh(self, div: Divergence, y: NDArray[np.float64], start_point, goal_point,
                   start_tri: int, goal_tri: int, segment_inside) -> PathResult:
        t0 = time.perf_counter()
        goals = self._end_vertices(goal_tri)
        verts, evaluated, stuck = self.walk(div, y, self._end_vertices(start_tri), goals)
        reached = bool(np.isin(verts[-1], goals))
        if not reached:
            raise NoPathError(f"no path on the mesh from {tuple(start_point)} to "
                              f"{tuple(goal_point)}: they are not connected")
        pts = [np.asarray(start_point, float)[None], self.mesh.vertices[verts]]
        end = self.mesh.vertices[verts[-1]]
        if not segment_inside(end, goal_point):
            # The goal's triangle had only boundary vertices: go through its centroid.
            pts.append(self.mesh.vertices[self.mesh.triangles[goal_tri]].mean(axis=0)[None])
        pts.append(np.asarray(goal_point, float)[None])
        P = np.concatenate(pts)
        return PathResult(P, polyline_length(P), len(verts) - 1, evaluated, stuck,
                          time.perf_counter() - t0, reached, "mesh", verts)

    # -- continuous descent ----------------------------------------------------------------
    def _triangle_data(self):
        if not hasattr(self, "_tri_cache"):
            self._tri_cache = triangle_data(self.mesh)
        return self._tri_cache

    def _coefficients(self, div: Divergence, phi, y):
        """``c_j`` with ``grad d = sum_j c_j grad phi_j`` (chain rule)."""
        if div.name == "l2":
            w = self.segment_lengths / self.segment_lengths.sum() if \
                self.segment_lengths is not None else np.full(len(y), 1.0 / len(y))
            return 2.0 * (phi - y) / w
        with np.errstate(all="ignore"):
            return div.derivative(np.maximum(phi, 1e-300) / y)

    def route_descent(self, div: Divergence, y, start_point, goal_point, start_tri: int,
                      goal_tri: int, segment_inside, *, max_steps: int | None = None
                      ) -> PathResult:
        """Continuous gradient descent from ``start_point`` (rules in the module docstring)."""
        t0 = time.perf_counter()
        m = self.mesh
        V, F, Phi = m.vertices, m.triangles, self.Phi
        G, nbr, vt_ptr, vt_idx, h = self._triangle_data()
        goal_zone = set(vt_idx[vt_ptr[v]:vt_ptr[v + 1]].tolist() for v in F[goal_tri]) \
            if False else set(np.concatenate([vt_idx[vt_ptr[v]:vt_ptr[v + 1]]
                                              for v in F[goal_tri]]).tolist())
        max_steps = max_steps or 20 * int(np.sqrt(len(F))) + 1000
        z = np.asarray(start_point, dtype=np.float64)
        goal = np.asarray(goal_point, dtype=np.float64)
        t = int(start_tri)
        pts = [z.copy()]
        evaluated = 0
        saddle_steps = 0
        stuck = 0
        reached = False
        at_vertex = -1
        best_d, since_best = np.inf, 0
        eps = 1e-9 * h
        for _ in range(max_steps):
            if at_vertex < 0 and (t == goal_tri or (t in goal_zone and segment_inside(z, goal))):
                pts.append(goal)
                reached = True
                break
            if at_vertex >= 0:
                nxt = self._leave_vertex(div, y, at_vertex)
                evaluated += nxt[2]
                if nxt[0] == "triangle":
                    t, at_vertex = nxt[1], -1
                    continue
                if nxt[0] == "vertex":
                    at_vertex = nxt[1]
                    z = V[at_vertex].copy()
                    pts.append(z)
                    saddle_steps += 1
                    if at_vertex in set(F[goal_tri].tolist()):
                        pts.append(goal)
                        reached = True
                        break
                    continue
                break  # a discrete local minimum: fall back to the greedy walk below
            lam = _bary(V[F[t]], z)
            Pt = Phi[F[t]]
            phi = lam @ Pt
            gphi = G[t].T @ Pt  # (2, n): constant gradients of the coordinates
            d = float(np.sum(y * div.f(np.maximum(phi, 1e-300) / y))) if div.name != "l2" \
                else 0.0
            evaluated += 1
            g = gphi @ self._coefficients(div, phi, y)
            gn = float(np.hypot(g[0], g[1]))
            if div.name != "l2":
                if d < best_d * (1 - 1e-14):
                    best_d, since_best = d, 0
                else:
                    since_best += 1
            if not np.isfinite(gn) or gn <= 1e-12 * max(abs(d), 1e-300) / h or since_best > 50:
                # Saddle or stall: one greedy step from the nearest vertex of this triangle.
                v = int(F[t][int(np.argmax(lam))])
                z = V[v].copy()
                pts.append(z)
                at_vertex = v
                since_best = 0
                continue
            direction = -g / gn
            rate = G[t] @ direction
            with np.errstate(divide="ignore", invalid="ignore"):
                s_exit = np.where(rate < 0, -lam / rate, np.inf)
            i = int(np.argmin(s_exit))
            s = float(s_exit[i])
            z_new = z + s * direction
            # Did we leave through (near) a vertex?
            lam_new = _bary(V[F[t]], z_new)
            near = np.flatnonzero(lam_new > 1 - 1e-9)
            if len(near):
                v = int(F[t][near[0]])
                z = V[v].copy()
                pts.append(z)
                at_vertex = v
                continue
            t_next = int(nbr[t, i])
            a, b = F[t][(i + 1) % 3], F[t][(i + 2) % 3]
            if t_next >= 0:
                # Valley test: does the next triangle's direction point straight back?
                phi2 = _bary(V[F[t_next]], z_new) @ Phi[F[t_next]]
                g2 = (G[t_next].T @ Phi[F[t_next]]) @ self._coefficients(div, phi2, y)
                evaluated += 1
                back = _corner_opposite(F[t_next], a, b)
                if G[t_next][back] @ (-g2) < 0 or s <= eps:
                    if s > eps:
                        z = z_new
                        pts.append(z.copy())
                    v = _slide(V, a, b, z, -(g + g2))
                    z = V[v].copy()
                    pts.append(z)
                    at_vertex = v
                    continue
                z = z_new
                pts.append(z.copy())
                t = t_next
                continue
            # A boundary edge: slide along it to the downhill end.
            z = z_new
            pts.append(z.copy())
            v = _slide(V, a, b, z, -g)
            z = V[v].copy()
            pts.append(z)
            at_vertex = v
        if not reached:
            # Last resort: the greedy mesh walk from here (counted as stuck).
            stuck += 1
            here = at_vertex if at_vertex >= 0 else int(F[t][int(np.argmax(_bary(V[F[t]], z)))])
            starts = np.array([here]) if not m.is_boundary[here] else self._end_vertices(t)
            if m.is_boundary[here]:
                pts.append(V[starts].mean(axis=0))
            verts, ev, st = self.walk(div, y, starts, self._end_vertices(goal_tri))
            evaluated += ev
            stuck += st
            pts.extend(V[verts])
            end = V[verts[-1]]
            if not segment_inside(end, goal):
                pts.append(V[F[goal_tri]].mean(axis=0))
            pts.append(goal)
            reached = bool(np.isin(verts[-1], self._end_vertices(goal_tri)))
        P = _dedupe(np.asarray(pts))
        return PathResult(P, polyline_length(P), len(P) - 1, evaluated, stuck,
                          time.perf_counter() - t0, reached, "descent",
                          info={"saddle_steps": saddle_steps})

    def _leave_vertex(self, div, y, v: int):
        """From vertex v: ("triangle", t, evals) entering t downhill, ("vertex", u, evals)
        stepping to a lower neighbour, or ("stuck", v, evals)."""
        G, nbr, vt_ptr, vt_idx, h = self._triangle_data()
        F = self.mesh.triangles
        phi = self.Phi[v]
        best, best_norm = -1, 0.0
        evals = 0
        if not self.mesh.is_boundary[v]:
            c = self._coefficients(div, phi, y)
            for t in vt_idx[vt_ptr[v]:vt_ptr[v + 1]]:
                g = (G[t].T @ self.Phi[F[t]]) @ c
                evals += 1
                direction = -g
                corner = int(np.flatnonzero(F[t] == v)[0])
                others = [(corner + 1) % 3, (corner + 2) % 3]
                rates = G[t][others] @ direction
                gn = float(np.hypot(*g))
                if np.all(rates > 0) and gn > best_norm:
                    best, best_norm = int(t), gn
        if best >= 0:
            return ("triangle", best, evals)
        nb = self.neighbours(v)
        d = self.vertex_distance(div, y, np.r_[v, nb])
        evals += len(nb) + 1
        j = int(np.argmin(d[1:]))
        if d[1 + j] < d[0]:
            return ("vertex", int(nb[j]), evals)
        return ("stuck", v, evals)


def _bary(T, z):
    a, b, c = T
    det = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])
    l1 = ((z[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (z[1] - a[1])) / det
    l2 = ((b[0] - a[0]) * (z[1] - a[1]) - (z[0] - a[0]) * (b[1] - a[1])) / det
    return np.array([1.0 - l1 - l2, l1, l2])


def _corner_opposite(tri, a, b) -> int:
    for i in range(3):
        if tri[i] != a and tri[i] != b:
            return i
    raise AssertionError("edge not in triangle")


def _slide(V, a, b, z, direction) -> int:
    """The end of edge ab that ``direction`` points to from z (along the edge)."""
    e = V[b] - V[a]
    return int(b) if float(e @ direction) >= 0 else int(a)


def _dedupe(P):
    keep = np.r_[True, np.any(np.abs(np.diff(P, axis=0)) > 0, axis=1)]
    return P[keep]


def triangle_data(mesh):
    """Per-triangle constants of the descent.

    Returns
    -------
    G : (t, 3, 2) gradients of the barycentric coordinates (constant per triangle)
    nbr : (t, 3) the triangle across the edge opposite each corner, -1 on the boundary
    vt_ptr, vt_idx : CSR lists of the triangles around each vertex
    h : mean edge length
    """
    V, F = mesh.vertices, mesh.triangles
    P = V[F]
    area2 = ((P[:, 1, 0] - P[:, 0, 0]) * (P[:, 2, 1] - P[:, 0, 1])
             - (P[:, 2, 0] - P[:, 0, 0]) * (P[:, 1, 1] - P[:, 0, 1]))
    G = np.empty((len(F), 3, 2))
    for i in range(3):
        e = P[:, (i + 2) % 3] - P[:, (i + 1) % 3]
        G[:, i, 0] = -e[:, 1] / area2
        G[:, i, 1] = e[:, 0] / area2
    # Strategy: key each directed edge (a, b) of corner i by min/max; the two triangles that
    # share an undirected edge meet in a sort.
    k = len(V)
    a = np.concatenate([F[:, 1], F[:, 2], F[:, 0]])
    b = np.concatenate([F[:, 2], F[:, 0], F[:, 1]])
    corner = np.repeat(np.arange(3), len(F))
    tri = np.tile(np.arange(len(F)), 3)
    key = np.minimum(a, b) * k + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    same = np.flatnonzero(ks[1:] == ks[:-1])
    nbr = -np.ones((len(F), 3), dtype=np.int64)
    i1, i2 = order[same], order[same + 1]
    nbr[tri[i1], corner[i1]] = tri[i2]
    nbr[tri[i2], corner[i2]] = tri[i1]
    counts = np.bincount(F.ravel(), minlength=k)
    vt_ptr = np.concatenate([[0], np.cumsum(counts)])
    vt_idx = np.argsort(F.ravel(), kind="stable") // 3
    h = float(np.mean(np.linalg.norm(P[:, 1] - P[:, 0], axis=1)))
    return G, nbr, vt_ptr, vt_idx, h


ROUTE_METHODS = ("mesh", "descent")
