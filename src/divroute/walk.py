"""Walking a straight segment through the triangles of a mesh: whether it stays inside the
meshed domain, and the channel of triangles and edges it crosses (for a funnel).

The rule, with ``tol = mesh.tolerance`` (1e-9 of the mesh's diagonal, at least a few ulps of
its coordinates):

* a point is *in* triangle t when its signed distance to each of t's three edge lines is at
  least ``-tol`` (t grown by tol);
* the walk starts in the hint triangle when p lies inside it; when p is on the hint's
  boundary or outside it, in the triangle sharing a corner with the hint that holds p and
  reaches farthest along pq (so a channel starts where the segment does);
* from the current triangle it moves to one sharing a corner with it that holds the segment
  where the current one lets go of it (up to a gap of tol) and reaches farther along pq: the
  neighbour across the edge where the segment leaves, when it does, else the one reaching
  farthest;
* pq is *inside* when the walk reaches a triangle holding q.  It fails where no triangle
  continues the segment: where it leaves the mesh across a boundary edge or vertex.

So the closed meshed domain counts as inside: segments along boundary edges, through
boundary vertices, touching the boundary from within, or with p or q on it are inside;
p == q is inside when p is in the mesh.  Up to the grown corners (a point may be
``tol / sin(angle / 2)`` outside a convex corner), this is "every point of pq lies within tol
of the union of the triangles", which the tests check against shapely.  A point outside the
mesh by more than tol (one that point location snapped from the domain's sliver outside the
meshed boundary) is outside.  Each move lies strictly farther along pq, so no triangle is
visited twice and the walk ends.

The channel lists the triangles from p's to q's, consecutive ones sharing an edge: where the
walk passes through a vertex it goes around that vertex through the triangles between, the
shorter way that stays in the mesh (a pinch vertex, where no way does, is a portal with both
ends at it).  Each shared edge is a portal, given as (left, right) vertices seen walking
from p to q.

Cost (office, measured): a leg of a few mesh spacings from a given triangle, 2.5 us per
:func:`segment_inside` call with warm caches; at k = 200k from random vertices (cold
caches), 6.5 us each in :func:`segments_inside` and 9 us per call; a segment across the
domain, about 40 us (0.25 us per triangle crossed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._jit import njit


@dataclass(frozen=True)
class Channel:
    """The result of walking segment pq.

    Attributes
    ----------
    inside : bool, whether pq stays in the meshed domain (the module's rule)
    triangles : (m,) int64, the triangles walked through, from p's (to q's when inside);
        consecutive ones share an edge
    portals : (m - 1, 2) int64, the shared edges as (left, right) vertices seen from p
    """

    inside: bool
    triangles: NDArray[np.int64]
    portals: NDArray[np.int64]


# --------------------------------------------------------------------------- numba kernels

@njit
def _interval(V, F, t, px, py, qx, qy, tol):
    """(lo, hi, edge, depth): the parameters s in [0, 1] where p + s (q - p) is in triangle
    t grown by tol (lo > hi: none), the corner whose opposite edge bounds hi (-1: none), and
    how far p lies inside t (its least signed distance to t's edge lines)."""
    lo = 0.0
    hi = 1.0
    edge = -1
    depth = np.inf
    for i in range(3):
        a = F[t, (i + 1) % 3]
        b = F[t, (i + 2) % 3]
        ax = V[a, 0]
        ay = V[a, 1]
        ex = V[b, 0] - ax
        ey = V[b, 1] - ay
        length = math.sqrt(ex * ex + ey * ey)
        d0 = (ex * (py - ay) - ey * (px - ax)) / length
        d1 = (ex * (qy - ay) - ey * (qx - ax)) / length
        if d0 < depth:
            depth = d0
        slope = d1 - d0
        if slope > 0.0:
            s = (-tol - d0) / slope
            if s > lo:
                lo = s
        elif slope < 0.0:
            s = (-tol - d0) / slope
            if s < hi:
                hi = s
                edge = i
        elif d0 < -tol:
            return 1.0, 0.0, -1, depth
    return lo, hi, edge, depth


@njit
def _corner(F, t, v):
    for j in range(3):
        if F[t, j] == v:
            return j
    return -1


@njit
def _around(F, nbr, t, n, v, step, limit, left, right, tris):
    """Rotate about vertex v from triangle t to n (step 1: counter-clockwise, 2: clockwise),
    appending the crossed portals and the triangles after t; the number of moves, or -1 if
    the boundary comes first."""
    x = t
    moves = 0
    while x != n:
        if moves >= limit:
            return -1
        i = (_corner(F, x, v) + step) % 3
        y = nbr[x, i]
        if y < 0:
            return -1
        if tris is not None:
            left.append(F[x, (i + 2) % 3])
            right.append(F[x, (i + 1) % 3])
            tris.append(y)
        x = y
        moves += 1
    return moves


@njit
def _walk(V, F, nbr, vt_ptr, vt_idx, t0, px, py, qx, qy, tol, channel):
    """The walk of the module docstring from triangle t0: (inside, triangles, left, right)."""
    tris = [np.int64(0)]
    tris.pop()
    left = [np.int64(0)]
    left.pop()
    right = [np.int64(0)]
    right.pop()
    dx = qx - px
    dy = qy - py
    length = math.sqrt(dx * dx + dy * dy)
    gap = tol / length if length > 0.0 else 0.0
    t = -1
    cur = -1.0
    lo, hi, edge, depth = _interval(V, F, t0, px, py, qx, qy, tol)
    if lo <= 0.0 and lo <= hi:
        t = t0
        cur = hi
    if t < 0 or depth <= tol:
        # p is on the hint's boundary (at a corner, on an edge) or outside it: start in the
        # triangle around that holds p and the segment farthest, where the segment begins.
        for j in range(3):
            v = F[t0, j]
            for pos in range(vt_ptr[v], vt_ptr[v + 1]):
                c = vt_idx[pos]
                lo, hi, e, _ = _interval(V, F, c, px, py, qx, qy, tol)
                if lo <= 0.0 and lo <= hi and hi > cur:
                    t = c
                    cur = hi
                    edge = e
    if t < 0:
        return False, tris, left, right
    tris.append(t)
    while cur < 1.0:
        n = -1
        n_edge = -1
        best = cur
        if edge >= 0:  # across the edge where the segment leaves t first
            c = nbr[t, edge]
            if c >= 0:
                lo, hi, e, _ = _interval(V, F, c, px, py, qx, qy, tol)
                if lo <= cur + gap and hi > best:
                    n = c
                    best = hi
                    n_edge = e
        if n < 0:  # through a corner (or along an edge): every triangle sharing a corner
            for j in range(3):
                v = F[t, j]
                for pos in range(vt_ptr[v], vt_ptr[v + 1]):
                    c = vt_idx[pos]
                    if c == t:
                        continue
                    lo, hi, e, _ = _interval(V, F, c, px, py, qx, qy, tol)
                    if lo <= cur + gap and hi > best:
                        n = c
                        best = hi
                        n_edge = e
        if n < 0:
            return False, tris, left, right
        if channel:
            _link(F, nbr, vt_ptr, t, n, tris, left, right)
        t = n
        cur = best
        edge = n_edge
    return True, tris, left, right


@njit
def _link(F, nbr, vt_ptr, t, n, tris, left, right):
    """Append the portals and triangles from t to n (sharing an edge or a vertex)."""
    for i in range(3):
        if nbr[t, i] == n:
            left.append(F[t, (i + 2) % 3])
            right.append(F[t, (i + 1) % 3])
            tris.append(n)
            return
    v = -1
    for j in range(3):
        if _corner(F, n, F[t, j]) >= 0:
            v = F[t, j]
            break
    limit = vt_ptr[v + 1] - vt_ptr[v]
    # Count both ways first, then record the shorter (counter-clockwise on a tie).
    ccw = _around(F, nbr, t, n, v, 1, limit, left, right, None)
    cw = _around(F, nbr, t, n, v, 2, limit, left, right, None)
    if ccw >= 0 and (cw < 0 or ccw <= cw):
        _around(F, nbr, t, n, v, 1, limit, left, right, tris)
    elif cw >= 0:
        _around(F, nbr, t, n, v, 2, limit, left, right, tris)
    else:
        left.append(v)
        right.append(v)
        tris.append(n)


@njit
def _walk_many(V, F, nbr, vt_ptr, vt_idx, T0, P, Q, tol):
    out = np.zeros(len(P), np.bool_)
    for i in range(len(P)):
        if T0[i] >= 0:
            ok, _, _, _ = _walk(V, F, nbr, vt_ptr, vt_idx, T0[i], P[i, 0], P[i, 1], Q[i, 0],
                                Q[i, 1], tol, False)
            out[i] = ok
    return out


# --------------------------------------------------------------------------- public API

def _arrays(mesh):
    T = mesh.topology
    return mesh.vertices, mesh.triangles, T.nbr, T.vt_ptr, T.vt_idx


def _start_triangles(mesh, P: NDArray[np.float64]) -> NDArray[np.int64]:
    tri, _ = mesh.find_triangles(P, mesh.tolerance)
    return tri


def walk_segment(mesh, p: ArrayLike, q: ArrayLike, tri_p: int | None = None, *,
                 tol: float | None = None) -> Channel:
    """Walk segment pq through the mesh (numba): inside or not, and its channel.

    Parameters
    ----------
    mesh : Mesh
    p, q : (2,) points
    tri_p : int, optional, a triangle holding p, or sharing a corner with one that does
        (default: located)
    tol : float, optional, the tolerance of the rule (default ``mesh.tolerance``; the
        tautening retries a segment with a larger one, :mod:`divroute.taut`)

    Returns
    -------
    Channel
    """
    (px, py), (qx, qy) = _xy(p), _xy(q)
    if tri_p is None:
        tri_p = int(_start_triangles(mesh, np.array([[px, py]]))[0])
        if tri_p < 0:
            return Channel(False, np.zeros(0, np.int64), np.zeros((0, 2), np.int64))
    tol = mesh.tolerance if tol is None else float(tol)
    ok, tris, left, right = _walk(*_arrays(mesh), int(tri_p), px, py, qx, qy, tol, True)
    return Channel(bool(ok), np.asarray(tris, dtype=np.int64).reshape(-1),
                   np.stack([np.asarray(left, dtype=np.int64).reshape(-1),
                             np.asarray(right, dtype=np.int64).reshape(-1)], axis=1))


def segment_inside(mesh, p: ArrayLike, q: ArrayLike, tri_p: int | None = None) -> bool:
    """Whether segment pq stays inside the meshed domain (the module's rule), by the walk;
    ``tri_p`` as in :func:`walk_segment`."""
    (px, py), (qx, qy) = _xy(p), _xy(q)
    if tri_p is None:
        tri_p = int(_start_triangles(mesh, np.array([[px, py]]))[0])
        if tri_p < 0:
            return False
    # Python floats and ints: numba's dispatch types them several times faster than numpy
    # scalars (a short leg is walked in about 1.5 us, dispatch included).
    ok, _, _, _ = _walk(*_arrays(mesh), int(tri_p), px, py, qx, qy, mesh.tolerance, False)
    return bool(ok)


def segments_inside(mesh, P: ArrayLike, Q: ArrayLike, tri_p: ArrayLike | None = None
                    ) -> NDArray[np.bool_]:
    """:func:`segment_inside` for the segments P[i] Q[i] (N, 2), in one compiled loop;
    ``tri_p`` (N,) optional start triangles (default: located)."""
    P = np.ascontiguousarray(P, dtype=np.float64).reshape(-1, 2)
    Q = np.ascontiguousarray(Q, dtype=np.float64).reshape(-1, 2)
    if P.shape != Q.shape:
        raise ValueError(f"P and Q must have the same shape, got {P.shape} and {Q.shape}")
    T0 = _start_triangles(mesh, P) if tri_p is None else np.asarray(tri_p, np.int64)
    T0 = np.where(np.isfinite(P).all(axis=1) & np.isfinite(Q).all(axis=1), T0, -1)
    return _walk_many(*_arrays(mesh), np.ascontiguousarray(T0, dtype=np.int64).reshape(-1),
                      P, Q, mesh.tolerance)


def _xy(p) -> tuple[float, float]:
    try:
        x, y = float(p[0]), float(p[1])
    except TypeError:  # an array of shape (1, 2)
        x, y = (float(c) for c in np.asarray(p, dtype=np.float64).reshape(2))
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"a segment end must be a finite point, got ({x}, {y})")
    return x, y


# --------------------------------------------------------------------------- the plain twin

def walk_segment_reference(mesh, p: ArrayLike, q: ArrayLike, tri_p: int | None = None, *,
                           tol: float | None = None) -> Channel:
    """Plain-Python twin of :func:`walk_segment`, the tests' reference: the same rule and
    the same floating-point operations, so the same answer and channel."""
    V, F = mesh.vertices, mesh.triangles
    T = mesh.topology
    tol = mesh.tolerance if tol is None else float(tol)
    (px, py), (qx, qy) = _xy(p), _xy(q)
    empty = Channel(False, np.zeros(0, np.int64), np.zeros((0, 2), np.int64))
    if tri_p is None:
        tri_p = int(_start_triangles(mesh, np.array([[px, py]]))[0])
        if tri_p < 0:
            return empty

    def interval(t):
        lo, hi, edge, depth = 0.0, 1.0, -1, math.inf
        for i in range(3):
            a, b = F[t, (i + 1) % 3], F[t, (i + 2) % 3]
            ax, ay = float(V[a, 0]), float(V[a, 1])
            ex, ey = float(V[b, 0]) - ax, float(V[b, 1]) - ay
            length = math.sqrt(ex * ex + ey * ey)
            d0 = (ex * (py - ay) - ey * (px - ax)) / length
            d1 = (ex * (qy - ay) - ey * (qx - ax)) / length
            depth = min(depth, d0)
            slope = d1 - d0
            if slope == 0.0:
                if d0 < -tol:
                    return 1.0, 0.0, -1, depth
                continue
            s = (-tol - d0) / slope
            if slope > 0.0:
                lo = max(lo, s)
            elif s < hi:
                hi, edge = s, i
        return lo, hi, edge, depth

    def around_corners(t):
        return [int(c) for v in F[t] for c in T.vertex_triangles(v)]

    length = math.hypot(qx - px, qy - py)
    gap = tol / length if length > 0.0 else 0.0
    lo, hi, edge, depth = interval(tri_p)
    t, cur = (tri_p, hi) if lo <= 0.0 and lo <= hi else (-1, -1.0)
    if t < 0 or depth <= tol:
        for c in around_corners(tri_p):
            lo, hi, e, _ = interval(c)
            if lo <= 0.0 and lo <= hi and hi > cur:
                t, cur, edge = c, hi, e
    if t < 0:
        return empty
    tris, portals = [t], []
    while cur < 1.0:
        cands = [int(T.nbr[t, edge])] if edge >= 0 and T.nbr[t, edge] >= 0 else []
        step = _best(interval, cands, cur, gap)
        if step is None:
            step = _best(interval, [c for c in around_corners(t) if c != t], cur, gap)
        if step is None:
            return Channel(False, np.asarray(tris, np.int64),
                           np.asarray(portals, np.int64).reshape(-1, 2))
        n, cur, edge = step
        _link_reference(F, T, t, n, tris, portals)
        t = n
    return Channel(True, np.asarray(tris, np.int64), np.asarray(portals, np.int64).reshape(-1, 2))


def _best(interval, candidates, cur, gap):
    """The first candidate reaching farthest beyond cur that holds the segment at cur."""
    best = None
    for c in candidates:
        lo, hi, e, _ = interval(c)
        if lo <= cur + gap and hi > (cur if best is None else best[1]):
            best = (c, hi, e)
    return best


def _link_reference(F, T, t, n, tris, portals):
    across = np.flatnonzero(T.nbr[t] == n)
    if len(across):
        i = int(across[0])
        portals.append((int(F[t, (i + 2) % 3]), int(F[t, (i + 1) % 3])))
        tris.append(n)
        return
    v = int(next(u for u in F[t] if u in F[n]))
    ways = []
    for step in (1, 2):  # counter-clockwise, clockwise
        x, way = t, []
        while x != n and len(way) < T.vt_ptr[v + 1] - T.vt_ptr[v]:
            i = (int(np.flatnonzero(F[x] == v)[0]) + step) % 3
            y = int(T.nbr[x, i])
            if y < 0:
                break
            way.append(((int(F[x, (i + 2) % 3]), int(F[x, (i + 1) % 3])), y))
            x = y
        if x == n:
            ways.append(way)
    if not ways:
        portals.append((v, v))
        tris.append(n)
        return
    way = min(ways, key=len)  # the first (counter-clockwise) on a tie
    for portal, y in way:
        portals.append(portal)
        tris.append(y)
