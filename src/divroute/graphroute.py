"""Graph routes between points on the dense mesh: in through the catchment, greedy between
sites, out through the catchment, in one compiled call.

The *catchment* of a site graph (:class:`Catchment`) gives every mesh vertex the site it
reaches first along the mesh graph (a multi-source Dijkstra from the sites' mesh vertices,
:func:`vertex_catchment`; the mesh's geodesic Voronoi regions of the sites) and its next
vertex on the shortest mesh path there.  A route from point p:

1. p lies in its triangle (point location, :meth:`divroute.mesh.Mesh.locate`, by the same
   compiled call where the query has not located it; a point in the boundary sliver is
   located by the mesh at its nearest boundary point); the leg goes straight to
   that triangle's corner of largest barycentric weight (inside the triangle, which is
   convex), then along the mesh edges of the catchment's tree to its site's mesh vertex,
   then straight to the site (a site given as a point lies in a triangle of that vertex);
2. greedy routing on the site graph (:func:`divroute.routing.route_sites`; guaranteed to
   arrive, property (7)), along the stored edge polylines;
3. out to the goal the same way, reversed.

Every leg is inside the meshed domain by construction: mesh edges and straight segments in
one triangle.  The legs zig-zag along mesh edges; the route's tautening
(:mod:`divroute.taut`, the default) pulls them straight.  No shapely and no visibility test
is in the query: the cost is the greedy loop and the polyline, a few microseconds.

The catchment is built with the graph (0.1-0.2 s at k = 200k) and stored in the model file
(version 3); a graph read from an older file gets it on its first route.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ._jit import njit
from .errors import NoPathError
from .locate import _find_one
from .mesh import _clipped_weights
from .path import _length
from .routing import _next_hop
from .taut import _kernel_arrays, _pull_route


@dataclass(frozen=True, eq=False)
class Catchment:
    """Per mesh vertex: ``site`` (k,) int64, the site it joins (-1 where no site is
    reachable), and ``parent`` (k,) int64, its next vertex on the shortest mesh path to that
    site's vertex (-1 at a site's vertex and where unreachable)."""

    site: NDArray[np.int64]
    parent: NDArray[np.int64]


def vertex_catchment(mesh, site_vertices, *, distances: bool = False):
    """The catchment of sites at mesh vertices ``site_vertices`` (m,): a multi-source
    Dijkstra on the mesh graph (Euclidean edge lengths).  Where two sites share a vertex,
    the first one keeps it.  With ``distances``, also each vertex's mesh distance to its
    site ((k,) float64, inf where unreachable): ``(catchment, dist)``."""
    from scipy.sparse.csgraph import dijkstra

    sv = np.asarray(site_vertices, dtype=np.int64)
    k = mesh.n_vertices
    first = np.full(k, -1, np.int64)
    first[sv[::-1]] = np.arange(len(sv))[::-1]  # the first site at each vertex
    sources = np.unique(sv)
    dist, pred, src = dijkstra(mesh.adjacency, indices=sources, min_only=True,
                               return_predecessors=True)
    src = np.asarray(src, np.int64)
    site = np.where(src >= 0, first[np.maximum(src, 0)], -1)
    parent = np.asarray(pred, np.int64)
    parent[parent < 0] = -1
    catch = Catchment(site.astype(np.int64), parent)
    return (catch, np.asarray(dist, np.float64)) if distances else catch


def _chain(parent, v: int) -> list[int]:
    """Vertices from v up the catchment tree to its site's vertex."""
    out = [v]
    while parent[out[-1]] >= 0:
        out.append(int(parent[out[-1]]))
    return out


def voronoi_edges(mesh, points, catch: Catchment, dist) -> tuple[NDArray[np.int64], list,
                                                                  NDArray[np.float64]]:
    """The dual of the sites' geodesic Voronoi diagram on the mesh: two sites are
    neighbours where their catchments meet across a mesh edge (u, v).  Each pair's path is
    the one through its cheapest crossing, ``dist[u] + |uv| + dist[v]``: the site's point,
    down the catchment tree from its vertex to u, across to v, up to the other site's
    vertex, and its point.  Every piece is a mesh edge, or a straight step from a site's
    point to the corner of its triangle, so the path lies in the meshed domain.

    Returns
    -------
    edges : (e, 2) int64, site pairs, smaller first, in lexicographic order
    polylines : list of (p, 2) float64, the path of each edge, from its first site
    cost : (e,) float64, the mesh length of the path between the sites' vertices (an upper
        bound on their mesh geodesic distance)
    """
    T = mesh.topology
    E = T.edges
    su, sv = catch.site[E[:, 0]], catch.site[E[:, 1]]
    cross = (su != sv) & (su >= 0) & (sv >= 0)
    E, su, sv = E[cross], su[cross], sv[cross]
    V = mesh.vertices
    cost = dist[E[:, 0]] + np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1) + dist[E[:, 1]]
    swap = su > sv
    a = np.where(swap, sv, su)
    b = np.where(swap, su, sv)
    ua = np.where(swap, E[:, 1], E[:, 0])  # the crossing edge's end in a's cell
    vb = np.where(swap, E[:, 0], E[:, 1])
    order = np.lexsort((cost, b, a))
    a, b, ua, vb, cost = a[order], b[order], ua[order], vb[order], cost[order]
    first = np.r_[True, (a[1:] != a[:-1]) | (b[1:] != b[:-1])] if len(a) else np.zeros(0, bool)
    a, b, ua, vb, cost = a[first], b[first], ua[first], vb[first], cost[first]
    polylines = []
    P = np.asarray(points, dtype=np.float64)
    for i in range(len(a)):
        chain = _chain(catch.parent, int(ua[i]))[::-1] + _chain(catch.parent, int(vb[i]))
        polylines.append(np.concatenate([P[[a[i]]], V[chain], P[[b[i]]]]))
    return np.stack([a, b], axis=1).astype(np.int64).reshape(-1, 2), polylines, cost


_lock = threading.Lock()


def catchment_of(graph, mesh) -> Catchment | None:
    """The graph's catchment on ``mesh``, computed once (under a lock) when the graph has
    none yet; None for a graph whose sites carry no mesh vertices."""
    if graph.catchment is None and graph.vertices is not None:
        with _lock:
            if graph.catchment is None:
                graph.catchment = vertex_catchment(mesh, graph.vertices)
    return graph.catchment


def edge_polylines(graph) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The edge polylines concatenated (N, 2) with offsets (e + 1,), cached on the graph."""
    flat = graph.__dict__.get("_flat_polylines")
    if flat is None:
        sizes = np.array([len(p) for p in graph.polylines], dtype=np.int64)
        off = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        P = (np.ascontiguousarray(np.concatenate(graph.polylines), dtype=np.float64)
             if len(graph.polylines) else np.zeros((0, 2)))
        flat = (P, off)
        graph.__dict__["_flat_polylines"] = flat
    return flat


@njit
def _leg(V, parent, corner, site_vertex, out, n):
    """Append the catchment path from ``corner`` to ``site_vertex`` to out[n:]; the new n,
    or -1 if the tree does not reach it (a corrupt catchment)."""
    v = corner
    steps = 0
    limit = len(parent)
    while True:
        out[n, 0] = V[v, 0]
        out[n, 1] = V[v, 1]
        n += 1
        if v == site_vertex:
            return n
        v = parent[v]
        steps += 1
        if v < 0 or steps > limit:
            return -1


@njit
def _route(V, F, start, goal, st, sw, gt, gw, csite, cparent, spoints, svert, indptr,
           indices, edge_index, edges, D, poly, poly_off, sites, out):
    """The whole route into ``out`` (points) and ``sites``: (points, sites) counts, or
    (-1, entry, exit) when the catchment or the greedy routing fails."""
    # Ends: the corner of largest weight, its site.
    c0 = F[st, np.argmax(sw)]
    c1 = F[gt, np.argmax(gw)]
    s0 = csite[c0]
    s1 = csite[c1]
    if s0 < 0 or s1 < 0:
        return -1, s0, s1
    # Greedy between the sites: always to the neighbour strictly closest to s1.
    m = len(spoints)
    ns = 0
    cur = s0
    sites[ns] = cur
    ns += 1
    while cur != s1:
        best = _next_hop(indptr, indices, D, s1, cur)
        if best < 0 or ns > m:
            return -2, s0, s1
        cur = best
        sites[ns] = cur
        ns += 1
    n = 0
    out[n, 0] = start[0]
    out[n, 1] = start[1]
    n += 1
    n = _leg(V, cparent, c0, svert[s0], out, n)
    if n < 0:
        return -1, s0, s1
    out[n, 0] = spoints[s0, 0]
    out[n, 1] = spoints[s0, 1]
    n += 1
    for i in range(ns - 1):
        a = sites[i]
        b = sites[i + 1]
        e = -1
        for p in range(indptr[a], indptr[a + 1]):
            if indices[p] == b:
                e = edge_index[p]
                break
        lo = poly_off[e]
        hi = poly_off[e + 1]
        if edges[e, 0] == a:
            for j in range(lo + 1, hi):
                out[n, 0] = poly[j, 0]
                out[n, 1] = poly[j, 1]
                n += 1
        else:
            for j in range(hi - 2, lo - 1, -1):
                out[n, 0] = poly[j, 0]
                out[n, 1] = poly[j, 1]
                n += 1
    # The exit leg: the catchment path from the goal's corner, written reversed.
    a = n
    n = _leg(V, cparent, c1, svert[s1], out, n)
    if n < 0:
        return -1, s0, s1
    i, j = a, n - 1
    while i < j:
        for c in range(2):
            tmp = out[i, c]
            out[i, c] = out[j, c]
            out[j, c] = tmp
        i += 1
        j -= 1
    out[n, 0] = goal[0]
    out[n, 1] = goal[1]
    n += 1
    # Consecutive repeats (a site at its vertex, a point at a corner) are dropped.
    w = 1
    for r in range(1, n):
        if out[r, 0] != out[w - 1, 0] or out[r, 1] != out[w - 1, 1]:
            out[w, 0] = out[r, 0]
            out[w, 1] = out[r, 1]
            w += 1
    return w, ns, 0


#: The weights given to :func:`_route_ends` where it locates the ends itself.
_NO_WEIGHTS = np.zeros(3)


@njit
def _route_ends(loc, G, ends, st, sw, gt, gw, out, sites):
    """The route between the ends (2, 2) in one call: located here when ``st`` < 0 (the
    mesh's point locator and clipped weights, :meth:`divroute.mesh.Mesh.locate_checked`'s
    rule for points in triangles), else in triangles st and gt with weights sw and gw;
    then :func:`_route`, the points' length and the evaluated count.

    Returns (status, points, sites, length, evaluated, s0, s1): status 0, or 1 where an end
    lies in no triangle (the caller locates it: the boundary sliver), or :func:`_route`'s
    -1 (the catchment misses an end) and -2 (greedy routing stuck between sites s0 and
    s1)."""
    V, F, x0, y0, inv_h, nx, ny, ptr, tri, tol = loc
    csite, cparent, spoints, svert, indptr, indices, edge_index, edges, D, poly, off = G
    if st < 0:
        st = _find_one(V, F, x0, y0, inv_h, nx, ny, ptr, tri, ends[0, 0], ends[0, 1], tol)
        gt = _find_one(V, F, x0, y0, inv_h, nx, ny, ptr, tri, ends[1, 0], ends[1, 1], tol)
        if st < 0 or gt < 0:
            return 1, np.zeros((0, 2)), np.zeros(0, np.int64), 0.0, 0, -1, -1
        both = np.empty(2, np.int64)
        both[0] = st
        both[1] = gt
        W = _clipped_weights(V, F, both, ends)
        sw = W[0]
        gw = W[1]
    n, a, b = _route(V, F, ends[0], ends[1], st, sw, gt, gw, csite, cparent, spoints, svert,
                     indptr, indices, edge_index, edges, D, poly, off, sites, out)
    if n < 0:
        return n, np.zeros((0, 2)), np.zeros(0, np.int64), 0.0, 0, a, b
    # Plain loops, no slices: each kind of array operation adds to the time the compiled
    # code takes to load from the cache.
    P = np.empty((n, 2))
    for i in range(n):
        P[i, 0] = out[i, 0]
        P[i, 1] = out[i, 1]
    hops = np.empty(a, np.int64)
    evaluated = 1  # every neighbour of every site left on the way, and the last site
    for i in range(a):
        hops[i] = sites[i]
        if i < a - 1:
            evaluated += indptr[sites[i] + 1] - indptr[sites[i]]
    return 0, P, hops, _length(P), evaluated, hops[0], hops[a - 1]


def capacity(graph, mesh) -> int:
    """An upper bound on a route's points: two catchment paths (each at most k vertices),
    every edge polyline once per hop (at most m hops), and the ends."""
    _, off = edge_polylines(graph)
    longest = graph.__dict__.get("_longest_polyline")
    if longest is None:
        longest = graph.__dict__["_longest_polyline"] = int(np.diff(off).max(initial=2))
    return 2 * mesh.n_vertices + graph.m * longest + 8


def _buffers(graph, mesh, ws):
    """The kernel's output buffers (points, sites), the thread's own when ``ws`` is given."""
    size = capacity(graph, mesh)

    def make():
        return np.empty((size, 2)), np.empty(graph.m + 1, np.int64)

    # Keyed by the sizes too: the kernel writes without bounds checks, and a graph built
    # later may reuse a freed one's id.
    return make() if ws is None else ws.cached(("graph-route", id(graph), size, graph.m), make)


@njit
def _route_ends_taut(loc, G, ends, st, sw, gt, gw, out, sites, K):
    """:func:`_route_ends`, then the route pulled taut through the navmesh in the same call
    (:func:`divroute.taut._pull_route`, K its arrays: the route's check that it stays inside,
    :meth:`divroute.planner.Planner.route`): _route_ends's results, then whether the pull
    went through (the route starts in a navmesh triangle and no segment leaves the domain),
    the taut points and their length.  Where it did not, the caller pulls the raw route
    itself (:func:`divroute.taut.taut`: from the boundary, or naming the segment)."""
    status, P, hops, length, evaluated, a, b = _route_ends(loc, G, ends, st, sw, gt, gw, out,
                                                           sites)
    if status != 0:
        return status, P, hops, length, evaluated, a, b, False, P, length
    ok, T, taut_length = _pull_route(K, P)
    return status, P, hops, length, evaluated, a, b, ok, T, taut_length


def route_through_catchment(graph, mesh, catch: Catchment, q, ws=None, nav=None):
    """(points, sites, entry site, exit site, length, evaluated, taut) of the graph route
    for query q, or None when the catchment misses an end (see :func:`_route`), in one
    compiled call (:func:`_route_ends`) that also locates the ends where q has not (where an
    end lies in no triangle, q locates it, and a second call routes).  Given the navmesh
    ``nav``, the same call pulls the route taut (:func:`_route_ends_taut`): ``taut`` is then
    (points, length), or None where the pull is left to the caller (an end in the sliver,
    or a pull that does not go through); without ``nav`` it is None.

    Raises
    ------
    NoPathError
        If greedy routing is stuck (impossible in a verified graph: a corrupt one)."""
    poly, off = edge_polylines(graph)
    out, sites = _buffers(graph, mesh, ws)
    G = (catch.site, catch.parent, graph.points, graph.vertices, graph.indptr, graph.indices,
         graph.edge_index, graph.edges, graph.R, poly, off)
    loc = mesh.locator.kernel_args
    st, gt, sw, gw = q.location or (-1, -1, _NO_WEIGHTS, _NO_WEIGHTS)
    pulled = None
    if nav is not None and not any(q.in_sliver):
        status, P, hops, length, evaluated, a, b, ok, T, taut_length = _route_ends_taut(
            loc, G, q.ends, st, sw, gt, gw, out, sites, _kernel_arrays(nav))
        if ok:
            pulled = (T, taut_length)
    else:
        status, P, hops, length, evaluated, a, b = _route_ends(loc, G, q.ends, st, sw, gt, gw,
                                                               out, sites)
    if status == 1:  # an end in the boundary sliver: located by the mesh, which snaps it
        status, P, hops, length, evaluated, a, b = _route_ends(
            loc, G, q.ends, q.start_tri, q.start_weights, q.goal_tri, q.goal_weights, out,
            sites)
    if status == -2:
        raise NoPathError(f"greedy routing is stuck on the way from site {a} to site {b}")
    if status < 0:
        return None
    return P, hops, a, b, length, evaluated, pulled
