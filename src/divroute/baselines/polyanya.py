"""Exact Euclidean shortest paths by Polyanya: an any-angle A* over a triangulation of the
domain whose search nodes are (interval, root) pairs (Cui, Harabor & Grastien, IJCAI 2017).

The triangulation is the constrained Delaunay triangulation of the polygon's own rings, with
no Steiner points (:func:`divroute.navmesh.coarse_triangulation` of the
:class:`~divroute.domain.Domain`), so its vertices are the domain's vertices, bit for bit,
and the shortest path it finds is the exact domain's.  Nothing is precomputed beyond the
triangulation: a query costs memory in proportion to the nodes it generates.

Rules, as implemented here (``tol`` is 1e-12 of the bounding box's diagonal):

* **Node.** A root r (the start, or a boundary vertex) that sees every point of an interval
  [L, R] on an edge of a triangle T, L the end on the left as seen from r; the node enters T.
  ``g`` is the length of the path to r; ``h`` the length from r through the interval to the
  goal, reflected across the edge's line when the goal lies on r's side (the paper's
  heuristic; admissible), so ``f = g + h`` never overestimates.
* **Successors.** The rays from r through L and R, cast across T, cut its two far edges into
  the part r sees (observable successors, root r) and the parts r does not; where L (or R)
  is the vertex at that end of the edge and the vertex is a corner, the unseen part on that
  side is seen from the vertex (non-observable successors, root that vertex, ``g`` grown by
  its distance).  Corners are the vertices where the boundary does not turn towards the
  domain (reflex or flat: a taut path bends, or runs straight through a vertex, only there).
  A root on the line of its interval (a vertex root at the interval's end: the search turns
  around that vertex, triangle by triangle) sees all of T.  Successors across boundary edges
  and of zero length are dropped; a ray within ``tol`` of a vertex passes through it.
* **Goal.** In a triangle that holds the goal, the node also gives the goal: straight from r
  when the segment r -> goal crosses the interval, else through its nearer end.  The search
  ends when a goal node leaves the queue first (A*: its length is then the shortest).
* **Pruning.** A node whose root vertex was already reached with a shorter ``g`` (by more
  than ``tol``) is dropped (the paper's root-level pruning), as is a node that enters a
  triangle whose other two edges are boundary edges and which does not hold the goal (a
  dead end); a node with a single successor is followed at once, not queued (intermediate
  pruning).
* **Ends.** The start and the goal lie in one triangle, or within ``tol`` of an edge or
  vertex shared by several, which all count as theirs; a start and goal sharing a
  triangle see each other.

Memory: the engine holds the triangulation (:func:`engine_bytes` estimates it before it is
built); a query stores its nodes (:data:`BYTES_PER_NODE` each) and refuses with
:class:`~divroute.errors.ResourceLimitError` when they would pass its limit.

Cost (measured, shared 2-core machine, medians): 0.04 ms a query on the office (0.5 ms
for the visibility graph of :mod:`divroute.baselines.optimal`); 0.2 ms among 1,024 holes
(4,112 vertices; the visibility graph: 250 ms, after a 170 s build); 5-8 ms in a 257 x 257
maze (23k vertices) and 13-18 ms on a 512 x 512 grid with 20 % of its cells blocked at
random (165k vertices, 18,749 holes; 23k nodes expanded, at most 270k stored, about 50 MiB),
where the engine takes about 1 s and 80 MB at the peak of its build.
"""

from __future__ import annotations

import heapq
import math
import time

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._jit import njit
from ..errors import NoPathError, ResourceLimitError
from ..path import PathResult, polyline_length

#: Bytes a query stores per search node: the node (ten 8-byte fields) and its queue entry,
#: twice over while a list grows.
BYTES_PER_NODE = 2 * (10 * 8 + 16 + 8)
#: Bytes of the engine per vertex of the polygon, known before it is built: twice the 475
#: measured at the peak of the build of a 512 x 512 grid map with 20 % of its cells blocked
#: (165k vertices; Triangle's own arrays, the triangulation, its topology and point locator).
BYTES_PER_VERTEX = 1_000
#: Collinearity and snapping tolerance, in diagonals of the bounding box.
TOLERANCE = 1e-12

# Status codes of the search kernel.
_FOUND, _NO_PATH, _LIMIT = 0, 1, 2


# --------------------------------------------------------------------------- numba kernels

@njit
def _orient(ax, ay, bx, by, cx, cy):
    """Twice the signed area of (a, b, c): > 0 when c lies left of the line a -> b."""
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


@njit
def _side(ax, ay, bx, by, cx, cy, tol):
    """1, 0 or -1: c lies left of, within ``tol`` of, or right of the line a -> b."""
    o = _orient(ax, ay, bx, by, cx, cy)
    d = tol * math.hypot(bx - ax, by - ay)
    if o > d:
        return 1
    if o < -d:
        return -1
    return 0


@njit
def _cut(px, py, qx, qy, xx, xy, yx, yy, tol):
    """Where the line p q crosses segment x y, clamped to it and snapped to an end within
    ``tol`` of it (the end's own coordinates)."""
    ox = _orient(px, py, qx, qy, xx, xy)
    oy = _orient(px, py, qx, qy, yx, yy)
    t = ox / (ox - oy) if ox != oy else 0.5
    t = min(max(t, 0.0), 1.0)
    length = math.hypot(yx - xx, yy - xy)
    if t * length <= tol:
        return xx, xy
    if (1.0 - t) * length <= tol:
        return yx, yy
    return xx + t * (yx - xx), xy + t * (yy - xy)


@njit
def _through(px, py, lx, ly, rx, ry, qx, qy, tol):
    """The shortest way from p through interval [l, r] to q beyond it: (length, 0) straight,
    (length, 1) through l, (length, 2) through r."""
    d = tol * math.hypot(qx - px, qy - py)
    if _orient(px, py, qx, qy, lx, ly) < -d:  # q left of the ray p -> l
        return math.hypot(lx - px, ly - py) + math.hypot(qx - lx, qy - ly), 1
    if _orient(px, py, qx, qy, rx, ry) > d:  # q right of the ray p -> r
        return math.hypot(rx - px, ry - py) + math.hypot(qx - rx, qy - ry), 2
    return math.hypot(qx - px, qy - py), 0


@njit
def _h(px, py, lx, ly, rx, ry, gx, gy, tol):
    """The heuristic: the way from root p through [l, r] to the goal, the goal reflected
    across the interval's line when it lies on p's side."""
    dx, dy = rx - lx, ry - ly
    dd = dx * dx + dy * dy
    op = _orient(lx, ly, rx, ry, px, py)
    if dd == 0.0 or abs(op) <= tol * math.sqrt(dd):  # root on the line: only the bound
        return math.hypot(gx - px, gy - py)
    og = _orient(lx, ly, rx, ry, gx, gy)
    if og * op > 0.0:
        s = ((gx - lx) * dx + (gy - ly) * dy) / dd
        gx, gy = 2.0 * (lx + s * dx) - gx, 2.0 * (ly + s * dy) - gy
    return _through(px, py, lx, ly, rx, ry, gx, gy, 0.0)[0]


@njit
def _holds(V, F, t, x, y, tol):
    """Whether triangle t (counter-clockwise) holds (x, y) grown by ``tol``."""
    for i in range(3):
        a, b = F[t, (i + 1) % 3], F[t, (i + 2) % 3]
        ax, ay, bx, by = V[a, 0], V[a, 1], V[b, 0], V[b, 1]
        if _orient(ax, ay, bx, by, x, y) < -tol * math.hypot(bx - ax, by - ay):
            return False
    return True


@njit
def _holding(V, F, nbr, t0, x, y, tol):
    """The triangles holding (x, y) within ``tol``: t0 and those reached from it across
    edges within ``tol`` of the point (one, two across an edge, a fan at a vertex)."""
    out = [t0]
    i = 0
    while i < len(out):
        t = out[i]
        i += 1
        for j in range(3):
            u = nbr[t, j]
            if u < 0 or u in out:
                continue
            a, b = F[t, (j + 1) % 3], F[t, (j + 2) % 3]
            ax, ay, bx, by = V[a, 0], V[a, 1], V[b, 0], V[b, 1]
            if (abs(_orient(ax, ay, bx, by, x, y)) <= tol * math.hypot(bx - ax, by - ay)
                    and _holds(V, F, u, x, y, tol)):
                out.append(u)
    return np.array(out, dtype=np.int64)


@njit
def _member(t, tris):
    for u in tris:
        if u == t:
            return True
    return False


# Search nodes are kept in two flat lists, NF floats and NI integers a node: node i is
# nf[NF i:NF i + NF] = (g, f, lx, ly, rx, ry) and ni[NI i:NI i + NI] = (root, triangle
# entered or -1 for the goal, its corner opposite the entry edge (the goal's: 0 straight,
# 1 or 2 through the interval's left or right end, kept in lx, ly), parent or -1).
NF, NI = 6, 4


@njit
def _emit(F, nbr, goal_tris, gx, gy, tol, best, stamp, qid, nf, ni,
          parent, root, px, py, g, lx, ly, rx, ry, tn, lv, rv):
    """Add the node (root at (px, py), interval [l, r]) entering triangle tn across its edge
    lv -> rv (its left and right vertex as seen from the root), unless pruned."""
    if tn < 0 or math.hypot(rx - lx, ry - ly) <= tol:
        return
    kn = 0
    while F[tn, kn] == lv or F[tn, kn] == rv:
        kn += 1
    if (nbr[tn, (kn + 1) % 3] < 0 and nbr[tn, (kn + 2) % 3] < 0
            and not _member(tn, goal_tris)):
        return  # a dead end
    if root >= 0:
        if stamp[root] == qid:
            if g > best[root] + tol:
                return  # the root was reached by a shorter path
            best[root] = min(best[root], g)
        else:
            stamp[root] = qid
            best[root] = g
    nf.append(g)
    nf.append(g + _h(px, py, lx, ly, rx, ry, gx, gy, tol))
    nf.append(lx)
    nf.append(ly)
    nf.append(rx)
    nf.append(ry)
    ni.append(root)
    ni.append(tn)
    ni.append(kn)
    ni.append(parent)


@njit
def _expand(V, F, nbr, corner, goal_tris, sx, sy, gx, gy, tol, best, stamp, qid, nf, ni,
            i):
    """Add the successors of node i (and the goal, when its triangle holds it)."""
    r, T, k = ni[NI * i], ni[NI * i + 1], ni[NI * i + 2]
    g, lx, ly, rx, ry = nf[NF * i], nf[NF * i + 2], nf[NF * i + 3], nf[NF * i + 4], \
        nf[NF * i + 5]
    if r >= 0:
        px, py = V[r, 0], V[r, 1]
    else:
        px, py = sx, sy
    A, B, C = F[T, (k + 1) % 3], F[T, (k + 2) % 3], F[T, k]
    ax, ay, bx, by, cx, cy = V[A, 0], V[A, 1], V[B, 0], V[B, 1], V[C, 0], V[C, 1]
    right_t = nbr[T, (k + 1) % 3]  # across B -> C
    left_t = nbr[T, (k + 2) % 3]  # across C -> A
    if _member(T, goal_tris):
        cost, via = _through(px, py, lx, ly, rx, ry, gx, gy, tol)
        for x in (g + cost, g + cost, lx if via == 1 else rx, ly if via == 1 else ry, 0.0,
                  0.0):
            nf.append(x)
        for m in (r, -1, via, i):
            ni.append(m)
    at_l = px == lx and py == ly
    at_r = px == rx and py == ry
    if at_l or at_r or _side(lx, ly, rx, ry, px, py, tol) == 0:
        # The root is on the interval's line: turn at the nearer end's vertex, which sees
        # all of T.
        if at_l or (not at_r and math.hypot(lx - px, ly - py) < math.hypot(rx - px,
                                                                            ry - py)):
            X = A
        else:
            X = B
        if X != r and not corner[X]:
            return
        g1 = g + math.hypot(V[X, 0] - px, V[X, 1] - py)
        _emit(F, nbr, goal_tris, gx, gy, tol, best, stamp, qid, nf, ni,
              i, X, V[X, 0], V[X, 1], g1, cx, cy, bx, by, right_t, C, B)
        _emit(F, nbr, goal_tris, gx, gy, tol, best, stamp, qid, nf, ni,
              i, X, V[X, 0], V[X, 1], g1, ax, ay, cx, cy, left_t, A, C)
        return
    l_is_a = lx == ax and ly == ay
    turn_a = l_is_a and corner[A]
    r_is_b = rx == bx and ry == by
    turn_b = r_is_b and corner[B]
    side_l = _side(px, py, lx, ly, cx, cy, tol)
    if side_l >= 0:
        # C is left of (or on) the left ray: r sees only the edge B -> C.
        if r_is_b:
            rix, riy = bx, by
        else:
            rix, riy = _cut(px, py, rx, ry, bx, by, cx, cy, tol)
        if side_l > 0:
            lix, liy = _cut(px, py, lx, ly, bx, by, cx, cy, tol)
        else:
            lix, liy = cx, cy
        _emit(F, nbr, goal_tris, gx, gy, tol, best, stamp, qid, nf, ni,
              i, r, px, py, g, lix, liy, rix, riy, right_t, C, B)
        if turn_a:  # what r does not see left of the left ray, A sees
            ga = g + math.hypot(ax - px, ay - py)
            if side_l > 0:
                _emit(F, nbr, goal_tris, gx, gy, tol, best, stamp, qid, nf, ni,
                      i, A, ax, ay, ga, cx, cy, lix, liy, right_t, C, B)
            _emit(F, nbr, goal_tris, gx, gy, tol, best, stamp, qid, nf, ni,
                  i, A, ax, ay, ga, ax, ay, cx, cy, left_t, A, C)
        return
    # C is right of the left ray: the left ray leaves T through C -> A.
    if l_is_a:
        lix, liy = ax, ay
    else:
        lix, liy = _cut(px, py, lx, ly, cx, cy, ax, ay, tol)
    side_r = _side(px, py, rx, ry, cx, cy, tol)
    if side_r <= 0:
        # C is right of (or on) the right ray: r sees only the edge C -> A.
        if side_r < 0:
            rix, riy = _cut(px, py, rx, ry, cx, cy, ax, ay, tol)
        else:
            rix, riy = cx, cy
        _emit(F, nbr, goal_tris, gx, gy, tol, best, stamp, qid, nf, ni,
              i, r, px, py, g, lix, liy, rix, riy, left_t, A, C)
        if turn_b:  # what r does not see right of the right ray, B sees
            gb = g + math.hypot(bx - px, by - py)
            _emit(F, nbr, goal_tris, gx, gy, tol, best, stamp, qid, nf, ni,
                  i, B, bx, by, gb, cx, cy, bx, by, right_t, C, B)
            if side_r < 0:
                _emit(F, nbr, goal_tris, gx, gy, tol, best, stamp, qid, nf, ni,
                      i, B, bx, by, gb, rix, riy, cx, cy, left_t, A, C)
        return
    # C is between the rays: r sees parts of both far edges, split at C.
    if r_is_b:
        rix, riy = bx, by
    else:
        rix, riy = _cut(px, py, rx, ry, bx, by, cx, cy, tol)
    _emit(F, nbr, goal_tris, gx, gy, tol, best, stamp, qid, nf, ni,
          i, r, px, py, g, cx, cy, rix, riy, right_t, C, B)
    _emit(F, nbr, goal_tris, gx, gy, tol, best, stamp, qid, nf, ni,
          i, r, px, py, g, lix, liy, cx, cy, left_t, A, C)


@njit
def _path(V, nf, ni, i, sx, sy, gx, gy):
    """The polyline of goal node i: the start, the roots of its ancestors, the goal."""
    pts = [(gx, gy)]
    if ni[NI * i + 2] > 0:
        pts.append((nf[NF * i + 2], nf[NF * i + 3]))
    last = -2
    j = i
    while j >= 0:
        v = ni[NI * j]
        if v >= 0 and v != last:
            pts.append((V[v, 0], V[v, 1]))
        last = v
        j = ni[NI * j + 3]
    pts.append((sx, sy))
    p = len(pts)
    P = np.empty((p, 2))
    for m in range(p):
        P[p - 1 - m, 0] = pts[m][0]
        P[p - 1 - m, 1] = pts[m][1]
    return P


@njit
def _search(V, F, nbr, corner, start_tris, goal_tris, sx, sy, gx, gy, tol, max_nodes,
            best, stamp, qid):
    """Polyanya from (sx, sy) to (gx, gy): (status, length, path (p, 2), expanded,
    generated); status 0 found, 1 no path, 2 over ``max_nodes``.

    A node with exactly one successor is followed at once instead of queued (the paper's
    intermediate pruning); the goal is taken only when it leaves the queue."""
    for t in start_tris:
        if _member(t, goal_tris):
            P = np.empty((2, 2))
            P[0, 0], P[0, 1], P[1, 0], P[1, 1] = sx, sy, gx, gy
            return _FOUND, math.hypot(gx - sx, gy - sy), P, 0, 0
    nf = [0.0]
    nf.pop()
    ni = [np.int64(0)]
    ni.pop()
    for t in start_tris:
        for j in range(3):
            u = nbr[t, j]
            if u < 0 or _member(u, start_tris):
                continue
            a, b = F[t, (j + 1) % 3], F[t, (j + 2) % 3]
            if _side(V[a, 0], V[a, 1], V[b, 0], V[b, 1], sx, sy, tol) == 0:
                continue
            # Seen from inside t, the edge a -> b has b on the left.
            _emit(F, nbr, goal_tris, gx, gy, tol, best, stamp, qid, nf, ni,
                  -1, -1, sx, sy, 0.0, V[b, 0], V[b, 1], V[a, 0], V[a, 1], u, b, a)
    heap = [(0.0, np.int64(0))]
    heap.pop()
    for j in range(len(ni) // NI):
        heapq.heappush(heap, (nf[NF * j + 1], np.int64(j)))
    expanded = 0
    while len(heap) > 0:
        _, i = heapq.heappop(heap)
        while True:
            if ni[NI * i + 1] < 0:  # the goal
                return (_FOUND, nf[NF * i], _path(V, nf, ni, i, sx, sy, gx, gy), expanded,
                        len(ni) // NI)
            r = ni[NI * i]
            if r >= 0 and nf[NF * i] > best[r] + tol:
                break  # its root was reached by a shorter path since
            expanded += 1
            first = len(ni) // NI
            _expand(V, F, nbr, corner, goal_tris, sx, sy, gx, gy, tol, best, stamp, qid,
                    nf, ni, i)
            last = len(ni) // NI
            if last > max_nodes:
                return _LIMIT, 0.0, np.zeros((0, 2)), expanded, last
            if last - first == 1 and ni[NI * first + 1] >= 0:
                i = np.int64(first)
                continue
            for j in range(first, last):
                heapq.heappush(heap, (nf[NF * j + 1], np.int64(j)))
            break
    return _NO_PATH, 0.0, np.zeros((0, 2)), expanded, len(ni) // NI


# --------------------------------------------------------------------------- the engine

def corner_vertices(V: NDArray[np.float64], loop_vertices) -> NDArray[np.bool_]:
    """(n,) bool: the vertices where a path may bend or pass straight: the boundary does not
    turn towards the domain there (reflex, or flat to 1e-9 of the edges' lengths; the domain
    lies left of each loop)."""
    out = np.zeros(len(V), dtype=bool)
    for idx in loop_vertices:
        P = V[idx]
        a = P - np.roll(P, 1, axis=0)
        b = np.roll(P, -1, axis=0) - P
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        out[idx] = cross <= 1e-9 * np.hypot(*a.T) * np.hypot(*b.T)
    return out


def size_text(nbytes: float) -> str:
    """A number of bytes for a message: ``"24.0 KiB"``, ``"1.50 MiB"``, ``"2.00 GiB"``."""
    if nbytes < 2**20:
        return f"{nbytes / 2**10:.1f} KiB"
    if nbytes < 2**30:
        return f"{nbytes / 2**20:.2f} MiB"
    return f"{nbytes / 2**30:.2f} GiB"


def engine_bytes(domain) -> int:
    """The memory a :class:`Polyanya` engine of ``domain`` needs at the peak of its build
    (:data:`BYTES_PER_VERTEX` per vertex), known before it is built."""
    return BYTES_PER_VERTEX * sum(len(L) for L in domain.loops)


class Scratch:
    """A thread's scratch for Polyanya queries on n vertices: the best ``g`` of each root
    vertex, valid where ``stamp == qid`` (nothing n-sized is reset between queries)."""

    def __init__(self, n: int) -> None:
        self.best = np.empty(n)
        self.stamp = np.zeros(n, np.int64)
        self.qid = 0

    @property
    def nbytes(self) -> int:
        return int(self.best.nbytes + self.stamp.nbytes)


class Polyanya:
    """Exact shortest paths inside a polygon with holes by Polyanya (module docstring).

    Parameters
    ----------
    source : Domain or NavMesh
        The domain (triangulated here, its rings as they are), or its coarse triangulation
        (:func:`divroute.navmesh.coarse_triangulation` of the domain, or of loops that are
        the domain's rings).

    Read-only after construction: each query uses its own :class:`Scratch` (one per thread),
    so threads share one engine.

    Examples
    --------
    >>> from divroute import Domain
    >>> square = Domain([(0, 0), (3, 0), (3, 3), (0, 3)], [[(1, 1), (1, 2), (2, 2), (2, 1)]])
    >>> path = Polyanya(square).route((0.5, 0.5), (2.5, 2.5))
    >>> path.points.tolist(), round(path.length, 12)
    ([[0.5, 0.5], [2.0, 1.0], [2.5, 2.5]], 3.162277660168)
    """

    def __init__(self, source) -> None:
        from ..navmesh import NavMesh, coarse_triangulation

        t0 = time.perf_counter()
        nav = source if isinstance(source, NavMesh) else coarse_triangulation(source)
        self.nav = nav
        self.vertices = nav.vertices
        self.triangles = nav.triangles
        self.nbr = nav.topology.nbr
        self.corner = corner_vertices(nav.vertices, nav.loop_vertices)
        V = nav.vertices
        diagonal = float(np.hypot(*(V.max(axis=0) - V.min(axis=0))))
        self.tolerance = max(TOLERANCE * diagonal,
                             4 * np.finfo(np.float64).eps * float(np.abs(V).max()))
        nav.locator  # noqa: B018 - built now, shared read-only by the queries
        self.seconds = time.perf_counter() - t0

    @property
    def nbytes(self) -> int:
        """The triangulation, its neighbours, corner flags and point locator."""
        return int(self.vertices.nbytes + self.triangles.nbytes + self.nbr.nbytes
                   + self.corner.nbytes + self.nav.locator.nbytes)

    def scratch(self) -> Scratch:
        """A new per-thread scratch for :meth:`route`."""
        return Scratch(len(self.vertices))

    def _ends(self, x: float, y: float) -> NDArray[np.int64]:
        t = self.nav.triangle_at(x, y)
        if t < 0:
            raise NoPathError(f"({x:.6g}, {y:.6g}) lies in no triangle of the domain")
        return _holding(self.vertices, self.triangles, self.nbr, t, x, y, self.tolerance)

    def route(self, start: ArrayLike, goal: ArrayLike, *, scratch: Scratch | None = None,
              memory_limit: float | None = None) -> PathResult:
        """The shortest path from ``start`` to ``goal``, both (x, y) points inside.

        Parameters
        ----------
        start, goal : (x, y)
        scratch : Scratch, optional
            The calling thread's (:meth:`scratch`); a new one when omitted.
        memory_limit : float, optional
            Bytes the search's nodes may take (:data:`BYTES_PER_NODE` each); None: no limit.

        Returns
        -------
        PathResult
            ``points`` from start to goal bending only at corners; ``evaluated`` the nodes
            expanded; ``info`` holds ``generated``, the nodes made.

        Raises
        ------
        ResourceLimitError
            If the search's nodes would pass ``memory_limit``.
        NoPathError
            If a point lies in no triangle, or no path joins them.
        """
        s = np.asarray(start, dtype=np.float64).reshape(2)
        g = np.asarray(goal, dtype=np.float64).reshape(2)
        ws = scratch if scratch is not None else self.scratch()
        ws.qid += 1
        most = np.iinfo(np.int64).max  # the kernel's counters: a larger limit is no limit
        cap = most if memory_limit is None else int(min(memory_limit // BYTES_PER_NODE, most))
        status, length, P, expanded, generated = _search(
            self.vertices, self.triangles, self.nbr, self.corner,
            self._ends(s[0], s[1]), self._ends(g[0], g[1]), float(s[0]), float(s[1]),
            float(g[0]), float(g[1]), self.tolerance, cap, ws.best, ws.stamp, ws.qid)
        if status == _LIMIT:
            raise ResourceLimitError(
                f"the exact search stored {generated:,} nodes (about "
                f"{size_text(generated * BYTES_PER_NODE)}) between {tuple(s.tolist())} and "
                f"{tuple(g.tolist())}, over the limit of {size_text(memory_limit)}")
        if status == _NO_PATH:
            raise NoPathError(f"no path inside the domain from {tuple(s.tolist())} to "
                              f"{tuple(g.tolist())}")
        return PathResult(P, polyline_length(P), len(P) - 1, int(expanded), 0, 0.0, True,
                          "optimal", info={"generated": int(generated)})

    def __repr__(self) -> str:
        return (f"Polyanya(vertices={len(self.vertices):,}, triangles="
                f"{len(self.triangles):,}, corners={int(self.corner.sum()):,})")


__all__ = ["BYTES_PER_NODE", "BYTES_PER_VERTEX", "Polyanya", "Scratch", "corner_vertices",
           "engine_bytes", "size_text"]
