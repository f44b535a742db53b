"""Pulling a polyline taut: the shortest path with the same ends homotopic to it in the domain.

The input is traced through the coarse triangulation (:func:`divroute.navmesh.
coarse_triangulation`, no Steiner points), its back-and-forth crossings are cancelled, and
the funnel algorithm pulls a string through the sleeve of triangles that remains.  This is
the shortest-homotopic-path construction of Hershberger and Snoeyink (1994) with the funnel
of Lee and Preparata (1984) in the form Mononen's Recast/Detour uses ("simple stupid
funnel").

Rules, with ``tol = nav.tolerance`` (the walk's, :mod:`divroute.walk`):

* **Trace.** Segment after segment, from the triangle where the previous one ended (the
  first from the triangle holding the start, or, for a start outside the triangles by at
  most the slack below, the triangle of its nearest boundary edge).  A zero-length segment,
  and one whose end lies in the current triangle grown by ``tol``, stays in it (the grown
  triangle is convex and holds its start).  Otherwise the walk of :mod:`divroute.walk`
  gives the triangles and portals (shared edges, as (left, right) vertices seen crossing)
  the segment passes; where it crosses one edge into the triangle that holds its end, the
  walk's own tests in the walk's order give that answer without the walk's lists.  Where a
  walk starts in another triangle around a corner of the current one (the segment starts
  on its boundary), the triangles between are linked the way the walk links them.
* **Slack.** A segment the walk refuses with ``tol`` is walked again with
  ``nav.departure + tol`` (the dense mesh's documented departure from the domain, 1 % of its
  spacing; 0 for a navmesh built from a domain): a start or goal point that point location
  snapped from the sliver between the domain's boundary and the simplified loops, or a
  straight site-to-site edge checked against the domain rather than the mesh.  A polyline
  farther outside raises :class:`~divroute.errors.OutsideDomainError`.
* **Cancel.** Where the triangle sequence returns to the triangle it came from
  (``t_i == t_{i+2}``: in through an edge and straight back out through it), both crossings
  are dropped, repeatedly (one pass with a stack gives the fully reduced sequence).  Since
  every vertex of the coarse triangulation is on the boundary, its dual graph has one cycle
  per hole, and the reduced triangle sequence names the homotopy class (rel. end points).
* **Funnel.** The string is pulled through the reduced sleeve, portal by portal, from the
  start to the goal (exact float cross products, no epsilon; a point on the funnel's side is
  inside it; a portal end equal to the funnel's end on that side leaves the side as it is,
  which matters where the start lies on a portal and the funnel is flat; an apex equal to
  the previous one is not repeated).  The result bends only at portal ends, that is, at
  boundary vertices, and only at reflex ones; its ends are the input's ends exactly.  It
  lies in the union of the sleeve's triangles, so in the meshed domain (the start and goal
  may lie up to ``nav.departure`` outside it, where the domain is).

A single point is returned as it is (after checking it is in the domain); start == goal
gives the shortest loop of the input's class (a point, ``[s, s]``, when it is contractible).

Cost: see :func:`taut` (about 10 us per route at k = 200k).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._jit import njit
from .errors import OutsideDomainError, ParameterError
from .locate import _find_one
from .navmesh import NavMesh
from .walk import _interval, _link, _link_reference, _walk, walk_segment_reference

# Ids in a funnel's output that are not vertices of the navmesh.
START = -1
GOAL = -2


# --------------------------------------------------------------------------- numba kernels

@njit
def _holds(G, t, qx, qy, tol):
    """Whether q lies in triangle t grown by tol (G: ``NavMesh.edge_lines``)."""
    for i in range(3):
        if G[t, i, 0] * qx + G[t, i, 1] * qy + G[t, i, 2] < -tol:
            return False
    return True


@njit
def _one_crossing(V, F, nbr, t, px, py, qx, qy, tol):
    """The walk's answer, without its lists, where p lies deeper than tol in t and pq ends
    in the neighbour across the edge where it leaves t (the walk's own tests, in its
    order): (that neighbour, the edge's corner), else (-1, -1) and the walk decides."""
    lo, hi, edge, depth = _interval(V, F, t, px, py, qx, qy, tol)
    if not (lo <= 0.0 and lo <= hi) or depth <= tol or hi >= 1.0 or edge < 0:
        return -1, -1
    c = nbr[t, edge]
    if c < 0:
        return -1, -1
    dx = qx - px
    dy = qy - py
    length = math.sqrt(dx * dx + dy * dy)
    gap = tol / length if length > 0.0 else 0.0
    lo2, hi2, _, _ = _interval(V, F, c, px, py, qx, qy, tol)
    if lo2 <= hi + gap and hi2 > hi and hi2 >= 1.0:
        return c, edge
    return -1, -1


@njit
def _push(tris, left, right, u, l, r):
    """Cross portal (l, r) into triangle u, or cancel the previous crossing where u is the
    triangle before it (t_{i-1} == t_{i+1}); 1 when cancelled."""
    n = len(tris)
    if n >= 2 and tris[n - 2] == u:
        tris.pop()
        left.pop()
        right.pop()
        return 1
    tris.append(u)
    left.append(l)
    right.append(r)
    return 0


@njit
def _trace(V, F, G, nbr, vt_ptr, vt_idx, P, t0, tol, slack):
    """The reduced sleeve of polyline P from triangle t0: (failed segment or -1, triangles,
    left, right, crossings, cancelled, slack segments)."""
    tris = [np.int64(t0)]
    left = [np.int64(0)]
    left.pop()
    right = [np.int64(0)]
    right.pop()
    crossings = 0
    cancelled = 0
    slacked = 0
    t = np.int64(t0)
    for i in range(len(P) - 1):
        px = P[i, 0]
        py = P[i, 1]
        qx = P[i + 1, 0]
        qy = P[i + 1, 1]
        if px == qx and py == qy:
            continue
        if _holds(G, t, qx, qy, tol):
            continue  # p is in t (grown), q too, so the segment is: the walk stays in t
        n, e = _one_crossing(V, F, nbr, t, px, py, qx, qy, tol)
        if n >= 0:  # most crossings: over one edge into the triangle holding q
            crossings += 1
            cancelled += _push(tris, left, right, n, F[t, (e + 2) % 3], F[t, (e + 1) % 3])
            t = n
            continue
        ok, ct, cl, cr = _walk(V, F, nbr, vt_ptr, vt_idx, t, px, py, qx, qy, tol, True)
        if not ok and slack > tol:
            ok, ct, cl, cr = _walk(V, F, nbr, vt_ptr, vt_idx, t, px, py, qx, qy, slack, True)
            slacked += 1
        if not ok:
            return i, tris, left, right, crossings, 2 * cancelled, slacked
        if ct[0] != t:  # the walk started around a corner of t: link t to its start
            lt = [np.int64(0)]
            lt.pop()
            ll = [np.int64(0)]
            ll.pop()
            lr = [np.int64(0)]
            lr.pop()
            _link(F, nbr, vt_ptr, t, ct[0], lt, ll, lr)
            for j in range(len(lt)):
                crossings += 1
                cancelled += _push(tris, left, right, lt[j], ll[j], lr[j])
        for j in range(len(cl)):
            crossings += 1
            cancelled += _push(tris, left, right, ct[j + 1], cl[j], cr[j])
        t = ct[len(ct) - 1]
    return -1, tris, left, right, crossings, 2 * cancelled, slacked


@njit
def _cross(ax, ay, bx, by, cx, cy):
    """Twice the signed area of abc: > 0 when c is left of the ray a -> b."""
    return (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)


@njit
def _on_ray_before(ax, ay, bx, by, cx, cy):
    """c lies on the segment from a to b: collinear exactly, and not beyond either end."""
    if _cross(ax, ay, bx, by, cx, cy) != 0.0:
        return False
    d = (cx - ax) * (bx - ax) + (cy - ay) * (by - ay)
    return 0.0 <= d <= (bx - ax) * (bx - ax) + (by - ay) * (by - ay)


@njit
def _funnel(V, left, right, sx, sy, gx, gy):
    """The funnel over portals (left[i], right[i]) from s to g: the ids of the path's
    vertices (START, navmesh vertices, GOAL).

    Collinear points (grid maps are full of them) follow one rule: a new end that lies
    exactly on a side, between the apex and that side's end, tightens the funnel instead of
    crossing it.  Crossing made the path bend at the farther end: with the start and the
    goal on one portal (cell centres on a diagonal edge), the path went out to the portal's
    end and back; with the apex and a portal end collinear with a side, it went past that
    end.  The funnel then has both sides along one ray, and a later crossing bends at the
    end on the inside of the turn, as any other."""
    m = len(left)
    out = [np.int64(START)]
    ox = sx  # the last output point
    oy = sy
    ax = sx  # apex
    ay = sy
    apex = 0
    lx = sx
    ly = sy
    lid = np.int64(START)
    li = 0
    rx = sx
    ry = sy
    rid = np.int64(START)
    ri = 0
    i = 1
    steps = 0
    while i <= m + 1:
        # Each restart moves the apex to a later portal, so this is at most (m + 2)^2.
        steps += 1
        if steps > (m + 2) * (m + 2) + 8:
            raise RuntimeError("the funnel did not terminate")
        if i <= m:
            nl = left[i - 1]
            nr = right[i - 1]
            nlx = V[nl, 0]
            nly = V[nl, 1]
            nrx = V[nr, 0]
            nry = V[nr, 1]
        else:
            nl = np.int64(GOAL)
            nr = np.int64(GOAL)
            nlx = gx
            nly = gy
            nrx = gx
            nry = gy
        # The right side: tighten it, or it crosses the left one, whose end is then a bend.
        # An end equal to the side's current end changes nothing (with the start on a
        # portal the funnel is flat, and that end is collinear with the other side).
        if not (nrx == rx and nry == ry) and _cross(ax, ay, rx, ry, nrx, nry) >= 0.0:
            if ((ax == rx and ay == ry) or (ax == lx and ay == ly)
                    or _cross(ax, ay, lx, ly, nrx, nry) < 0.0
                    or _on_ray_before(ax, ay, lx, ly, nrx, nry)
                    or _on_ray_before(ax, ay, rx, ry, nrx, nry)):
                rx = nrx
                ry = nry
                rid = nr
                ri = i
            else:
                if not (lx == ox and ly == oy):
                    out.append(lid)
                    ox = lx
                    oy = ly
                ax = lx
                ay = ly
                apex = li
                rx = lx
                ry = ly
                rid = lid
                ri = li
                i = apex + 1
                continue
        # The left side, the mirror image.
        if not (nlx == lx and nly == ly) and _cross(ax, ay, lx, ly, nlx, nly) <= 0.0:
            if ((ax == lx and ay == ly) or (ax == rx and ay == ry)
                    or _cross(ax, ay, rx, ry, nlx, nly) > 0.0
                    or _on_ray_before(ax, ay, rx, ry, nlx, nly)
                    or _on_ray_before(ax, ay, lx, ly, nlx, nly)):
                lx = nlx
                ly = nly
                lid = nl
                li = i
            else:
                if not (rx == ox and ry == oy):
                    out.append(rid)
                    ox = rx
                    oy = ry
                ax = rx
                ay = ry
                apex = ri
                lx = rx
                ly = ry
                lid = rid
                li = ri
                i = apex + 1
                continue
        i += 1
    if len(out) > 1 and ox == gx and oy == gy:
        out.pop()  # a bend on the goal itself: the goal ends the path
    out.append(np.int64(GOAL))
    return out


@njit
def _taut(V, F, G, nbr, vt_ptr, vt_idx, P, t0, tol, slack):
    """Trace, cancel and funnel in one call: (failed segment, or -1, or -2 - i for a point
    i that is not finite; ids, points, length, crossings, cancelled, sleeve, slack
    segments)."""
    n = len(P)
    for i in range(n):
        if not (math.isfinite(P[i, 0]) and math.isfinite(P[i, 1])):
            return -2 - i, np.zeros(0, np.int64), np.zeros((0, 2)), 0.0, 0, 0, 0, 0
    bad, tris, left, right, crossings, cancelled, slacked = _trace(
        V, F, G, nbr, vt_ptr, vt_idx, P, t0, tol, slack)
    if bad >= 0:
        return (bad, np.zeros(0, np.int64), np.zeros((0, 2)), 0.0, crossings, cancelled,
                len(left), slacked)
    out = _funnel(V, left, right, P[0, 0], P[0, 1], P[n - 1, 0], P[n - 1, 1])
    ids = np.empty(len(out), np.int64)
    pts = np.empty((len(out), 2))
    length = 0.0
    for j in range(len(out)):
        v = out[j]
        ids[j] = v
        if v == START:
            pts[j, 0] = P[0, 0]
            pts[j, 1] = P[0, 1]
        elif v == GOAL:
            pts[j, 0] = P[n - 1, 0]
            pts[j, 1] = P[n - 1, 1]
        else:
            pts[j, 0] = V[v, 0]
            pts[j, 1] = V[v, 1]
        if j > 0:
            length += math.hypot(pts[j, 0] - pts[j - 1, 0], pts[j, 1] - pts[j - 1, 1])
    return -1, ids, pts, length, crossings, cancelled, len(left), slacked


@njit
def _pull(K, P, t0, taut):
    """Where P starts (when ``t0`` < 0: by the navmesh's point locator, as
    :meth:`~divroute.navmesh.NavMesh.triangle_at` finds it), then :func:`_taut` (``taut``)
    or the trace alone (its failed segment, or -1, as ``bad``), in one call: (t0, then
    _taut's results).  t0 is -1, with nothing done, where the locator finds no triangle
    (the caller then tries the boundary, :func:`start_triangle`).  K is
    :func:`_kernel_arrays`."""
    (V, F, G, nbr, vt_ptr, vt_idx), (x0, y0, inv_h, nx, ny, ptr, tri, loc_tol), \
        (tol, slack) = K
    if t0 < 0:
        t0 = _find_one(V, F, x0, y0, inv_h, nx, ny, ptr, tri, P[0, 0], P[0, 1], loc_tol)
        if t0 < 0:
            return -1, -1, np.zeros(0, np.int64), np.zeros((0, 2)), 0.0, 0, 0, 0, 0
    if taut:
        bad, ids, pts, length, crossings, cancelled, sleeve, slacked = _taut(
            V, F, G, nbr, vt_ptr, vt_idx, P, t0, tol, slack)
        return t0, bad, ids, pts, length, crossings, cancelled, sleeve, slacked
    bad, _, _, _, crossings, cancelled, slacked = _trace(V, F, G, nbr, vt_ptr, vt_idx, P, t0,
                                                         tol, slack)
    return t0, bad, np.zeros(0, np.int64), np.zeros((0, 2)), 0.0, crossings, cancelled, 0, \
        slacked


@njit
def _pull_route(K, P):
    """A compiled route's path pulled taut (:func:`_pull` from the navmesh's own location of
    its start): (whether the pull went through, the taut points, their length).  Where it
    did not (a start in no navmesh triangle, a segment leaving the domain, a single point),
    the caller pulls P with :func:`taut`, which tries the boundary or names the segment."""
    if len(P) < 2:
        return False, P, 0.0
    t0, bad, _, T, length, _, _, _, _ = _pull(K, P, -1, True)
    return t0 >= 0 and bad == -1, T, length


# --------------------------------------------------------------------------- public API

def _polyline(points: ArrayLike, *, check: bool = True) -> NDArray[np.float64]:
    """points as a contiguous (N, 2) float64 array, N >= 1; finite unless ``check`` is off
    (the kernel checks it then)."""
    try:
        P = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"points must be an (N, 2) array of numbers, got "
                             f"{type(points).__name__}") from exc
    if P.ndim == 1 and P.shape == (2,):
        P = P[None, :]
    if P.ndim != 2 or P.shape[1] != 2 or len(P) == 0:
        raise ParameterError(f"points must have shape (N, 2) with N >= 1, got {P.shape}")
    if not P.flags.c_contiguous:
        P = np.ascontiguousarray(P)
    if check or not (math.isfinite(P[0, 0]) and math.isfinite(P[0, 1])):
        finite = np.isfinite(P).all(axis=1)
        if not finite.all():
            raise _not_finite(P, int(np.flatnonzero(~finite)[0]))
    return P


def _not_finite(P, i):
    return ParameterError(f"points[{i}] = ({P[i, 0]}, {P[i, 1]}) is not finite")


def _check_nav(nav) -> None:
    # A mesh with interior vertices would let the funnel wrap around them: the homotopy
    # argument needs every vertex on the boundary.
    if not isinstance(nav, NavMesh):
        raise ParameterError(f"nav must be a NavMesh (divroute.navmesh.coarse_triangulation), "
                             f"got {type(nav).__name__}")


def _slack(nav) -> float:
    return float(nav.info.get("departure", 0.0)) + nav.tolerance


def _kernel_arrays(nav) -> tuple:
    """The navmesh as :func:`_pull` takes it: (V, F, edge lines, nbr, vt_ptr, vt_idx), its
    point locator's grid and tolerance, and (tol, slack); made once per navmesh (which is
    read-only), left behind when it is pickled."""
    hit = nav.__dict__.get("_pull_arrays")
    if hit is None:
        T, L = nav.topology, nav.locator
        hit = ((nav.vertices, nav.triangles, nav.edge_lines, T.nbr, T.vt_ptr, T.vt_idx),
               (*L.grid, L.tolerance),
               (float(nav.tolerance), _slack(nav)))
        nav.__dict__["_pull_arrays"] = hit
    return hit


def start_triangle(nav, p: ArrayLike) -> int:
    """The navmesh triangle holding point p (grown by the tolerance), else the triangle of
    the nearest boundary edge within ``nav.departure + tol``; OutsideDomainError when there
    is none."""
    x, y = float(p[0]), float(p[1])
    t = nav.triangle_at(x, y)
    if t >= 0:
        return t
    tri, _ = nav.find_triangles(np.array([[x, y]]), _slack(nav))
    if tri[0] < 0:
        raise OutsideDomainError(f"the polyline starts outside the domain, at ({x:.6g}, "
                                 f"{y:.6g})")
    return int(tri[0])


def _outside(P, bad):
    (x0, y0), (x1, y1) = P[bad], P[bad + 1]
    return OutsideDomainError(
        f"segment {bad} of the polyline, from ({x0:.6g}, {y0:.6g}) to ({x1:.6g}, {y1:.6g}), "
        "leaves the domain")


def taut(nav, points: ArrayLike) -> tuple[NDArray[np.float64], dict]:
    """The shortest path with the same ends homotopic to a polyline in the domain (numba).

    Parameters
    ----------
    nav : NavMesh
        The coarse triangulation (:func:`divroute.navmesh.coarse_triangulation`).
    points : (p, 2) array_like
        The polyline, p >= 1, inside the domain (the module's rules for the boundary and
        for rounding).

    Returns
    -------
    P : (r, 2) float64
        The taut path: ``P[0]`` and ``P[-1]`` are the input's ends, bit for bit, and the
        vertices between are reflex boundary vertices (``nav.vertices[info["vertices"]]``).
        A single input point comes back as it is, (1, 2).
    info : dict
        ``vertices`` (r - 2,) int64, the navmesh vertices it bends at; ``crossings``, the
        portals the trace crossed; ``cancelled``, how many of them cancelled in pairs;
        ``sleeve``, the portals that remained; ``slack``, the segments walked with the
        larger slack; ``length``.

    Raises
    ------
    ParameterError
        If ``points`` is not a finite (p, 2) array with p >= 1, or ``nav`` not a NavMesh.
    OutsideDomainError
        If a point or segment lies outside the domain beyond the slack; the message names
        the segment.

    Notes
    -----
    Cost at k = 200k on the office (2 cores; medians over 200 routes of each path's best of
    3 calls): 10 us for mesh paths (327 segments at the median), 12 us for descent paths
    (755), 12 us for graph paths (17), 14 us for A* paths (308); 95th percentiles 17-25 us.
    About 2 us of that is the call and the start's location; a segment that stays in its
    triangle costs 4 ns, one that crosses an edge about 0.2 us.

    Examples
    --------
    >>> from divroute import Domain
    >>> from divroute.navmesh import coarse_triangulation
    >>> nav = coarse_triangulation(Domain([(0, 0), (3, 0), (3, 3), (0, 3)],
    ...                                   [[(1, 1), (2, 1), (2, 2), (1, 2)]]))
    >>> P, info = taut(nav, [(0.5, 0.5), (0.5, 2.5), (2.5, 2.5), (2.5, 0.5)])
    >>> P.tolist(), round(info["length"], 6)       # around the hole, the long way
    ([[0.5, 0.5], [1.0, 2.0], [2.0, 2.0], [2.5, 0.5]], 4.162278)
    """
    _check_nav(nav)
    P = _polyline(points, check=False)
    if len(P) == 1:
        start_triangle(nav, P[0])
        return P.copy(), _info(np.array([START]), 0.0, 0, 0, 0, 0)
    K = _kernel_arrays(nav)
    t0, bad, ids, pts, length, crossings, cancelled, sleeve, slacked = _pull(K, P, -1, True)
    if t0 < 0:  # not in a triangle: from the nearest boundary edge, or outside
        t0, bad, ids, pts, length, crossings, cancelled, sleeve, slacked = _pull(
            K, P, start_triangle(nav, P[0]), True)
    if bad != -1:
        raise _outside(P, bad) if bad >= 0 else _not_finite(P, -2 - bad)
    return pts, _info(ids, length, crossings, cancelled, sleeve, slacked)


def leaving_segment(nav, points: ArrayLike) -> int:
    """The first segment of a polyline that leaves the domain, or -1 when it stays inside
    (numba: the trace of :func:`taut`, with its slack; a few microseconds for a route).

    This is the inside check of every route (:meth:`divroute.planner.Planner.route`): a
    segment passes when the walk through the coarse triangulation crosses no boundary edge
    by more than ``nav.departure + nav.tolerance``, the mesh's documented departure from the
    domain.  A single point is checked to lie in the domain the same way.

    Raises
    ------
    ParameterError
        If ``points`` is not a finite (p, 2) array with p >= 1.
    """
    _check_nav(nav)
    P = _polyline(points)
    K = _kernel_arrays(nav)
    t0, bad = _pull(K, P, -1, False)[:2] if len(P) > 1 else (-1, -1)
    if t0 < 0:  # not in a triangle (or a single point): from the boundary, or outside
        try:
            t0 = start_triangle(nav, P[0])
        except OutsideDomainError:
            return 0
        if len(P) == 1:
            return -1
        bad = _pull(K, P, t0, False)[1]
    return int(bad)


def _info(ids, length, crossings, cancelled, sleeve, slacked) -> dict:
    return {"vertices": ids[1:-1], "crossings": crossings, "cancelled": cancelled,
            "sleeve": sleeve, "slack": slacked, "length": length}


def sleeve(nav, points: ArrayLike, *, reduced: bool = True
           ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The triangles (m + 1,) and portals (m, 2) the polyline passes, as (left, right)
    navmesh vertices seen crossing; ``reduced`` (default) with back-and-forth crossings
    cancelled (numba; the plain twin is :func:`trace_reference` and
    :func:`cancel_reference`)."""
    _check_nav(nav)
    P = _polyline(points)
    T = nav.topology
    t0 = start_triangle(nav, P[0])
    if not reduced:
        tris, portals, _, bad = trace_reference(nav, P, t0)
        if bad >= 0:
            raise _outside(P, bad)
        return tris, portals
    bad, tris, left, right, *_ = _trace(nav.vertices, nav.triangles, nav.edge_lines, T.nbr,
                                        T.vt_ptr, T.vt_idx, P, t0, nav.tolerance,
                                        _slack(nav))
    if bad >= 0:
        raise _outside(P, bad)
    portals = np.stack([np.asarray(left, np.int64).reshape(-1),
                        np.asarray(right, np.int64).reshape(-1)], axis=1)
    return np.asarray(tris, np.int64), portals


def funnel(V: ArrayLike, portals: ArrayLike, start: ArrayLike, goal: ArrayLike
           ) -> NDArray[np.int64]:
    """The funnel (numba) from ``start`` to ``goal`` through portals (m, 2) of vertex ids
    into V (n, 2): the path's ids, START (-1) first and GOAL (-2) last."""
    V = np.ascontiguousarray(V, dtype=np.float64)
    E = np.ascontiguousarray(np.asarray(portals, dtype=np.int64).reshape(-1, 2))
    (sx, sy), (gx, gy) = (float(c) for c in start), (float(c) for c in goal)
    out = _funnel(V, np.ascontiguousarray(E[:, 0]), np.ascontiguousarray(E[:, 1]),
                  sx, sy, gx, gy)
    return np.asarray(out, dtype=np.int64)


# --------------------------------------------------------------------------- the plain twin

def trace_reference(nav, P: NDArray[np.float64], t0: int):
    """Plain twin of the trace, without cancellation: (triangles, portals, slack segments,
    failed segment or -1), by :func:`divroute.walk.walk_segment_reference`."""
    F, G = nav.triangles, nav.edge_lines
    T = nav.topology
    tol, slack = nav.tolerance, _slack(nav)
    tris, portals, slacked = [int(t0)], [], 0
    t = int(t0)
    for i in range(len(P) - 1):
        (px, py), (qx, qy) = P[i].tolist(), P[i + 1].tolist()
        if px == qx and py == qy or _holds_reference(G, t, qx, qy, tol):
            continue
        c = walk_segment_reference(nav, (px, py), (qx, qy), t)
        if not c.inside and slack > tol:
            c = walk_segment_reference(nav, (px, py), (qx, qy), t, tol=slack)
            slacked += 1
        if not c.inside:
            return (np.asarray(tris, np.int64), np.asarray(portals, np.int64).reshape(-1, 2),
                    slacked, i)
        if int(c.triangles[0]) != t:
            _link_reference(F, T, t, int(c.triangles[0]), tris, portals)
        tris.extend(int(u) for u in c.triangles[1:])
        portals.extend((int(a), int(b)) for a, b in c.portals)
        t = int(c.triangles[-1])
    return np.asarray(tris, np.int64), np.asarray(portals, np.int64).reshape(-1, 2), slacked, -1


def _holds_reference(G, t, qx, qy, tol) -> bool:
    for nx, ny, c in G[t].tolist():
        if nx * qx + ny * qy + c < -tol:
            return False
    return True


def cancel_reference(tris: ArrayLike, portals: ArrayLike):
    """Drop every excursion ``t_i == t_{i+2}`` (the triangle after next is the one before),
    rescanning until none is left: (triangles, portals, portals cancelled)."""
    tris = [int(t) for t in tris]
    portals = [tuple(int(v) for v in e) for e in np.asarray(portals).reshape(-1, 2)]
    dropped = 0
    changed = True
    while changed:
        changed = False
        for i in range(len(tris) - 2):
            if tris[i] == tris[i + 2]:
                del tris[i + 1:i + 3]
                del portals[i:i + 2]
                dropped += 2
                changed = True
                break
    return np.asarray(tris, np.int64), np.asarray(portals, np.int64).reshape(-1, 2), dropped


def funnel_reference(V: ArrayLike, portals: ArrayLike, start: ArrayLike, goal: ArrayLike
                     ) -> NDArray[np.int64]:
    """Plain twin of :func:`funnel`: the same rules and floating-point operations."""
    V = np.asarray(V, dtype=np.float64)
    E = np.asarray(portals, dtype=np.int64).reshape(-1, 2)
    s = (float(start[0]), float(start[1]))
    g = (float(goal[0]), float(goal[1]))
    ends = [((START, s), (START, s))]  # (left, right) as (id, point), start to goal
    for a, b in E:
        ends.append(((int(a), tuple(V[a].tolist())), (int(b), tuple(V[b].tolist()))))
    ends.append(((GOAL, g), (GOAL, g)))

    def cross(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])

    def on_ray_before(a, b, c):
        if cross(a, b, c) != 0.0:
            return False
        d = (c[0] - a[0]) * (b[0] - a[0]) + (c[1] - a[1]) * (b[1] - a[1])
        return 0.0 <= d <= (b[0] - a[0]) * (b[0] - a[0]) + (b[1] - a[1]) * (b[1] - a[1])

    out, last = [START], s
    apex, a = 0, s
    (lid, lp), li = (START, s), 0
    (rid, rp), ri = (START, s), 0
    i = 1
    while i < len(ends):
        (nl, nlp), (nr, nrp) = ends[i]
        if nrp != rp and cross(a, rp, nrp) >= 0.0:
            if (a == rp or a == lp or cross(a, lp, nrp) < 0.0
                    or on_ray_before(a, lp, nrp) or on_ray_before(a, rp, nrp)):
                rid, rp, ri = nr, nrp, i
            else:
                if lp != last:
                    out.append(lid)
                    last = lp
                a, apex = lp, li
                rid, rp, ri = lid, lp, li
                i = apex + 1
                continue
        if nlp != lp and cross(a, lp, nlp) <= 0.0:
            if (a == lp or a == rp or cross(a, rp, nlp) > 0.0
                    or on_ray_before(a, rp, nlp) or on_ray_before(a, lp, nlp)):
                lid, lp, li = nl, nlp, i
            else:
                if rp != last:
                    out.append(rid)
                    last = rp
                a, apex = rp, ri
                lid, lp, li = rid, rp, ri
                i = apex + 1
                continue
        i += 1
    if len(out) > 1 and last == g:
        out.pop()
    out.append(GOAL)
    return np.asarray(out, dtype=np.int64)


def taut_reference(nav, points: ArrayLike) -> tuple[NDArray[np.float64], dict]:
    """Plain-Python twin of :func:`taut` (trace by the plain walk, cancellation by
    rescanning, the plain funnel): the tests' reference."""
    _check_nav(nav)
    P = _polyline(points)
    if len(P) == 1:
        start_triangle(nav, P[0])
        return P.copy(), _info(np.array([START]), 0.0, 0, 0, 0, 0)
    t0 = start_triangle(nav, P[0])
    tris, portals, slacked, bad = trace_reference(nav, P, t0)
    if bad >= 0:
        raise _outside(P, bad)
    crossings = len(portals)
    tris, portals, cancelled = cancel_reference(tris, portals)
    ids = funnel_reference(nav.vertices, portals, P[0], P[-1])
    pts = np.array([P[0] if v == START else P[-1] if v == GOAL else nav.vertices[v]
                    for v in ids], dtype=np.float64)
    length = 0.0
    for (ax, ay), (bx, by) in zip(pts[:-1].tolist(), pts[1:].tolist()):
        length += math.hypot(bx - ax, by - ay)
    return pts, _info(ids, length, crossings, cancelled, len(portals), slacked)


__all__ = ["taut", "taut_reference", "sleeve", "funnel", "funnel_reference",
           "trace_reference", "cancel_reference", "start_triangle", "START", "GOAL"]
