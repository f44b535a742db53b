"""Greedy routing on a site graph: verification over all pairs, routes between points, and
the compact routing table a robot loads to route without the mesh (the paper's "9,000 real
values": m x n coordinates plus the adjacency)."""

from __future__ import annotations

import threading
import time

import numpy as np
from numpy.typing import NDArray

from ._jit import njit
from ._validate import as_point, point_text
from .divergence import get_divergence
from .errors import ModelFileError, NoPathError, OutsideDomainError, ParameterError
from .path import PathResult, polyline_length
from .query import PerThread
from .schema import TABLE_KIND, TABLE_VERSION, read_table, save_table  # noqa: F401
from .sitegraph import SiteDistances, SiteGraph, edge_csr, length_graph, order_row

#: How many of the nearest sites a point tries to see, nearest first, on the way in and out.
CANDIDATES = 16


@njit
def _next_hop(indptr, indices, D, t, cur):
    """The neighbour of ``cur`` strictly closest to target t in d_f, or -1."""
    best = -1
    dbest = D[t, cur]
    for p in range(indptr[cur], indptr[cur + 1]):
        u = indices[p]
        if D[t, u] < dbest:
            dbest = D[t, u]
            best = u
    return best


@njit
def _route_all(indptr, indices, D, sources, targets, max_hops):
    """Greedy-route every (source, target) pair; hops per pair, -1 where routing is stuck."""
    out = np.empty(len(sources), np.int64)
    for q in range(len(sources)):
        cur = sources[q]
        t = targets[q]
        hops = 0
        while cur != t:
            cur = _next_hop(indptr, indices, D, t, cur)
            if cur < 0 or hops > max_hops:
                hops = -1
                break
            hops += 1
        out[q] = hops
    return out


@njit
def _route_one(indptr, indices, D, s, t, buf):
    """Greedy route s -> t into buf; its length, or -1 if stuck."""
    cur = s
    n = 0
    buf[n] = cur
    while cur != t:
        cur = _next_hop(indptr, indices, D, t, cur)
        if cur < 0 or n + 1 >= len(buf):
            return -1
        n += 1
        buf[n] = cur
    return n + 1


def check_greedy(graph: SiteGraph, *, route_limit: int = 1000, samples: int = 200_000,
                 seed: int = 0) -> dict:
    """Verify property (7) for every ordered pair, and greedy-route pairs.

    All m (m - 1) pairs are routed for m <= ``route_limit``, a seeded sample of ``samples``
    pairs above that.  Returns a report with the violating pairs (there must be none).
    """
    t0 = time.perf_counter()
    bad = graph.violations()
    t_prop = time.perf_counter() - t0
    m = graph.m
    t0 = time.perf_counter()
    if m <= route_limit:
        s, t = np.nonzero(~np.eye(m, dtype=bool))
    else:
        rng = np.random.default_rng(seed)
        s = rng.integers(0, m, samples)
        t = rng.integers(0, m, samples)
        keep = s != t
        s, t = s[keep], t[keep]
    hops = _route_all(graph.indptr, graph.indices, graph.R, s.astype(np.int64),
                      t.astype(np.int64), m)
    t_route = time.perf_counter() - t0
    failed = np.stack([s[hops < 0], t[hops < 0]], axis=1)
    return {"m": m, "pairs_checked": m * (m - 1), "violations": bad.tolist(),
            "pairs_routed": int(len(s)), "routing_failures": failed.tolist(),
            "max_hops": int(hops.max(initial=0)), "mean_hops": float(hops[hops >= 0].mean())
            if np.any(hops >= 0) else 0.0, "property_seconds": t_prop,
            "routing_seconds": t_route, "ok": not len(bad) and not len(failed)}


def route_sites(graph: SiteGraph, s: int, t: int) -> NDArray[np.int64]:
    """Greedy route between two sites (numba kernel; no queue, no visited set)."""
    buf = np.empty(graph.m + 1, np.int64)
    n = _route_one(graph.indptr, graph.indices, graph.R, int(s), int(t), buf)
    if n < 0:
        raise NoPathError(f"greedy routing is stuck on the way from site {s} to site {t}")
    return buf[:n].copy()


def site_path_points(graph: SiteGraph, sites: NDArray[np.int64]) -> NDArray[np.float64]:
    """The polyline along the edges of a site sequence."""
    if len(sites) == 1:
        return graph.points[sites]
    parts = [graph.points[sites[:1]]]
    for a, b in zip(sites[:-1], sites[1:]):
        parts.append(graph.edge_polyline(int(a), int(b))[1:])
    return np.concatenate(parts)


class RoutingTable:
    """A self-contained routing table: sites, float32 coordinates, CSR adjacency, edge
    polylines and the domain, written by :meth:`save` and read by :func:`load_table`.

    ``route(start, goal)`` takes site indices or (x, y) points.  A point enters (and the goal
    leaves) through the nearest of its :attr:`CANDIDATES` nearest sites whose straight segment
    to it lies inside the domain; seeing none of them (in a winding corridor they lie behind
    walls), through the nearest of all the sites it sees; seeing no site at all, along the
    shortest path to its nearest site (Polyanya on the table's domain, made on first use).
    Never a path through a wall: ``reached=False`` with ``info["reason"]`` only in a corrupt
    table.  Points outside the domain raise :class:`OutsideDomainError`.

    No m x m matrix is kept: a route computes the distances ``d_f(t, .)`` of its target t
    with :class:`divroute.sitegraph.SiteDistances` (m x n work), the function that made the
    verified matrix of the planner's graph, so every decision is bit-for-bit the one
    :func:`check_greedy` verified.

    A table read from a version-1 file holds no domain: it routes between sites only.
    """

    CANDIDATES = CANDIDATES  # the nearest sites a point may enter through

    def __init__(self, points, coords, indptr, indices, edges, polylines, divergence,
                 augmented=None, *, segment_lengths=None, domain=None):
        self.points = np.asarray(points, dtype=np.float64)
        self.coords = np.asarray(coords, dtype=np.float32)
        self.divergence = get_divergence(divergence)
        self.edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        self.augmented = (np.zeros(len(self.edges), bool) if augmented is None
                          else np.asarray(augmented, bool))
        self.polylines = [np.asarray(q, dtype=np.float64) for q in polylines]
        m = len(self.points)
        if (self.points.ndim != 2 or self.points.shape[1] != 2 or self.coords.ndim != 2
                or len(self.coords) != m or len(self.polylines) != len(self.edges)
                or len(self.augmented) != len(self.edges)
                or self.edges.size and (self.edges.min() < 0 or self.edges.max() >= m)):
            raise ParameterError("routing table: inconsistent points, coordinates, edges and "
                                 "polylines")
        self.indptr, self.indices, self.edge_index = edge_csr(self.edges, m)
        if not (np.array_equal(self.indptr, indptr) and np.array_equal(self.indices, indices)):
            raise ModelFileError("routing table: the adjacency does not match its edges")
        self._degree = np.diff(self.indptr)
        # CSR entries keyed a * m + b, ascending: a route's edges are found in one search.
        self._keys = np.repeat(np.arange(m, dtype=np.int64), np.diff(self.indptr)) * m \
            + self.indices
        self.segment_lengths = (None if segment_lengths is None
                                else np.asarray(segment_lengths, dtype=np.float64))
        self.distances = SiteDistances(self.divergence, self.coords, self.segment_lengths)
        self.domain = domain
        self._grown = domain.grown() if domain is not None else None
        self._nav, self._nav_lock, self._exact = None, threading.Lock(), None
        self._geometry = PerThread(self._prepare) if domain is not None else None

    @property
    def m(self) -> int:
        return len(self.points)

    @property
    def n_values(self) -> int:
        """Real values a robot stores: coordinates plus site positions."""
        return int(self.coords.size + self.points.size)

    @property
    def degree(self) -> NDArray[np.int64]:
        return self._degree

    def neighbours(self, s: int) -> NDArray[np.int64]:
        return self.indices[self.indptr[s]:self.indptr[s + 1]]

    def row(self, t: int) -> NDArray[np.float64]:
        """``d_f(t, s)`` for every site s: row t of the graph's matrix ``D``."""
        return self.distances.row(int(t))

    def order(self, t: int) -> NDArray[np.float64]:
        """Row t of the order greedy routing decides by
        (:func:`divroute.sitegraph.order_row`: d_f, ties broken by distance), bit for bit
        the row of the graph's verified ``R``."""
        return order_row(self.row(t), self.points, t)

    def edge_polyline(self, a: int, b: int) -> NDArray[np.float64]:
        """The polyline of edge ab, oriented from a to b."""
        return self.path_points(np.array([a, b]))

    def path_points(self, sites) -> NDArray[np.float64]:
        """The polyline along the edges of a site sequence."""
        sites = np.asarray(sites, dtype=np.int64)
        if len(sites) < 2:
            return self.points[sites]
        a, b = sites[:-1], sites[1:]
        pos = np.minimum(np.searchsorted(self._keys, a * self.m + b), len(self._keys) - 1)
        if not np.all(self._keys[pos] == a * self.m + b):
            i = int(np.flatnonzero(self._keys[pos] != a * self.m + b)[0])
            raise ParameterError(f"sites {a[i]} and {b[i]} are not joined")
        e = self.edge_index[pos]
        forward = self.edges[e, 0] == a
        parts = [self.points[sites[:1]]]
        parts += [(self.polylines[k] if f else self.polylines[k][::-1])[1:]
                  for k, f in zip(e.tolist(), forward.tolist())]
        return np.concatenate(parts)

    # -- the domain ----------------------------------------------------------------------
    def _prepare(self):
        """This thread's prepared polygons: the domain, and the domain grown by 1e-9 of its
        diameter (rounding on the boundary counts as inside), copied from ones made once."""
        from .domain import thread_copy

        return thread_copy(self.domain.to_shapely()), thread_copy(self._grown)

    def segments_inside(self, p, Q) -> NDArray[np.bool_]:
        """Whether each straight segment from point p to Q[i] lies inside the domain (to
        1e-9 x diameter)."""
        import shapely

        Q = np.asarray(Q, dtype=np.float64).reshape(-1, 2)
        P = np.broadcast_to(np.asarray(p, dtype=np.float64), Q.shape)
        same = np.all(P == Q, axis=1)
        geoms = shapely.linestrings(np.stack([P, Q], axis=1))
        if same.any():  # a zero-length segment is its point
            geoms[same] = shapely.points(Q[same])
        return np.asarray(shapely.covers(self._geometry.get()[1], geoms), dtype=bool)

    def visible_site(self, p) -> int:
        """The nearest of the :attr:`CANDIDATES` sites nearest point p whose straight segment
        to p lies inside the domain, or -1."""
        return entry_site(self.points, p, lambda P, Q: self.segments_inside(p, Q),
                          candidates=self.CANDIDATES)

    def _end(self, p, what: str) -> tuple[int, NDArray | None]:
        if isinstance(p, (int, np.integer)) and not isinstance(p, bool):
            if not 0 <= int(p) < self.m:
                raise ParameterError(f"site index {p} is out of range 0..{self.m - 1}")
            return int(p), None
        if isinstance(p, (bool, np.bool_)):
            raise ParameterError(f"a route end is a site index or an (x, y) point, got {p!r}")
        P = as_point(p, what)  # the planner's rules: numbers only; a NaN point is outside
        if self.domain is None:
            raise ParameterError(
                "this routing table holds no domain (it was read from a version-1 file), so a "
                "route between (x, y) points cannot be checked to stay inside: route between "
                "site indices, or export the table again from its model (planner.export_table "
                "or `divroute export MODEL.npz -o TABLE.npz`)")
        import shapely

        if not shapely.contains_xy(self._geometry.get()[0], P[0], P[1]):
            raise OutsideDomainError(f"{what} {point_text(P[0], P[1])} is "
                                     f"{self.domain.where_outside(P)} the domain (or in a hole)")
        return -1, P

    def entry(self, p) -> tuple[int, NDArray[np.float64]]:
        """The site point p enters through and the leg from p to it ((q, 2), from p): the
        :meth:`visible_site` (a straight leg), else the nearest of all the sites that p
        sees, else the shortest path inside the domain to the site nearest p (exact,
        :class:`divroute.baselines.polyanya.Polyanya`).

        Raises
        ------
        NoPathError
            If no path joins p to that site (a site outside the domain: a corrupt table)."""
        p = np.asarray(p, dtype=np.float64)
        # Nearest first over all the sites: its first CANDIDATES are visible_site's.
        site = entry_site(self.points, p, lambda P, Q: self.segments_inside(p, Q),
                          candidates=self.m, batch=self.CANDIDATES)
        if site >= 0:
            return site, np.stack([p, self.points[site]])
        site = int(np.argmin(np.linalg.norm(self.points - p, axis=1)))
        return site, self.exact().route(p, self.points[site]).points

    def exact(self):
        """The exact shortest-path engine on the table's navmesh (made once, on first use:
        the entry of a point that sees no site)."""
        from .baselines.polyanya import Polyanya

        if self._exact is None:
            nav = self.navmesh()
            with self._nav_lock:
                if self._exact is None:
                    self._exact = Polyanya(nav)
        return self._exact

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items()
                if k not in ("_nav", "_nav_lock", "_exact")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._nav, self._nav_lock, self._exact = None, threading.Lock(), None

    def navmesh(self):
        """The coarse triangulation of the table's domain (no Steiner points), made once on
        first use: what ``route(..., taut=True)`` pulls paths taut in, without the mesh."""
        from .navmesh import coarse_triangulation

        if self._nav is None:
            with self._nav_lock:
                if self._nav is None:
                    self._nav = coarse_triangulation(self.domain)
        return self._nav

    def route(self, start, goal, *, taut: bool = False) -> PathResult:
        """Greedy route from ``start`` to ``goal`` (site indices or (x, y) points); with
        ``taut``, pulled taut in its homotopy class (:mod:`divroute.taut`, on the table's
        domain: no mesh needed), the greedy route kept in ``raw_points``.

        Returns
        -------
        PathResult
            ``method="table"``, ``vertices`` the sites visited.  ``reached=False`` with
            ``info["reason"]`` when a point reaches no site or greedy routing does not arrive
            (both only in a corrupt table); the points then end where the route stopped.

        Raises
        ------
        ParameterError
            A bad route end, or (x, y) points on a table without a domain.
        OutsideDomainError
            A point outside the domain, in a hole or on the boundary.
        """
        from ._validate import check_bool

        check_bool(taut, "taut")
        t0 = time.perf_counter()
        s, ps = self._end(start, "start")
        t, pg = self._end(goal, "goal")
        if ps is not None and pg is not None and ps[0] == pg[0] and ps[1] == pg[1]:
            # Already there: the one-point path, as Planner.route gives it (the entry leg
            # would go out to a site and back).
            return self._result(ps[None].copy(), np.zeros(0, np.int64), t0, True, {})
        info = {}
        legs = {}
        for p, what in ((ps, "start"), (pg, "goal")):
            if p is None:
                continue
            try:
                site, legs[what] = self.entry(p)
            except NoPathError as exc:  # a site outside the table's domain: a corrupt table
                reason = f"the {what} {point_text(p[0], p[1])} reaches no site: {exc}"
                return self._result(ps[None] if ps is not None else self.points[[s]],
                                    np.zeros(0, np.int64), t0, False, {"reason": reason})
            info["entry_site" if what == "start" else "exit_site"] = site
            if what == "start":
                s = site
            else:
                t = site
        buf = np.empty(self.m + 1, np.int64)
        n, status = _greedy_row(self.indptr, self.indices, self.order(t), s, t, buf)
        sites = buf[:n].copy()
        parts = [legs["start"][:-1]] if ps is not None else []
        parts.append(self.path_points(sites))
        if status == 0:
            if pg is not None:
                parts.append(legs["goal"][::-1][1:])
        else:
            info["reason"] = (f"greedy routing is stuck at site {int(sites[-1])} on the way to "
                              f"site {t}" if status == 1 else
                              f"greedy routing did not arrive at site {t} within {self.m} hops")
        pts = np.concatenate(parts)
        keep = np.ones(len(pts), bool)  # a point on its site appears once
        np.any(pts[1:] != pts[:-1], axis=1, out=keep[1:])
        pts = pts[keep]
        if taut and status == 0 and self.domain is not None:
            from .taut import taut as pull_taut

            raw = pts
            try:
                pts, _ = pull_taut(self.navmesh(), raw)
            except OutsideDomainError as exc:
                # Edges made on a mesh may stray from the domain's own corners by the mesh's
                # departure (1 % of its spacing), which the domain's navmesh does not allow.
                info["taut"] = f"not applied: {exc}"
                return self._result(raw, sites, t0, True, info)
            result = self._result(pts, sites, t0, True, info)
            result.raw_points, result.raw_length = raw, polyline_length(raw)
            result.seconds = time.perf_counter() - t0
            return result
        return self._result(pts, sites, t0, status == 0, info)

    def _result(self, pts, sites, t0, reached, info) -> PathResult:
        hops = max(len(sites) - 1, 0)
        evaluated = hops + int(self._degree[sites[:-1]].sum()) if len(sites) else 0
        return PathResult(pts, polyline_length(pts), hops, evaluated, 0,
                          time.perf_counter() - t0, bool(reached), "table", sites, info=info)

    def save(self, path):
        """Write the table (file version :data:`divroute.schema.TABLE_VERSION`)."""
        return save_table(self, path)

    def __repr__(self) -> str:
        return (f"<RoutingTable m={self.m} sites, n={self.coords.shape[1]} coords, "
                f"{len(self.edges)} edges, {self.n_values:,} real values"
                f"{'' if self.domain is not None else ', no domain'}>")


@njit
def _greedy_row(indptr, indices, row, s, t, buf):
    """Greedy route s -> t on the order ``row`` (:func:`divroute.sitegraph.order_row` of
    ``d_f(t, .)``) into buf: (sites written,
    status) with status 0 arrived, 1 stuck (no strictly closer neighbour), 2 out of hops
    (len(buf) - 1; distances strictly decrease, so only a corrupt table gets there)."""
    cur = s
    n = 0
    buf[n] = cur
    n += 1
    while cur != t:
        best = -1
        dbest = row[cur]
        for p in range(indptr[cur], indptr[cur + 1]):
            u = indices[p]
            if row[u] < dbest:
                dbest = row[u]
                best = u
        if best < 0:
            return n, 1
        if n >= len(buf):
            return n, 2
        cur = best
        buf[n] = cur
        n += 1
    return n, 0


def table_from_graph(graph: SiteGraph, domain=None) -> RoutingTable:
    """The routing table of a site graph; ``domain`` lets it route between points."""
    return RoutingTable(graph.points, graph.coords, graph.indptr, graph.indices, graph.edges,
                        graph.polylines, graph.divergence, graph.augmented,
                        segment_lengths=graph.segment_lengths, domain=domain)


def load_table(path) -> RoutingTable:
    """Read a routing table written by :meth:`RoutingTable.save` or
    :meth:`divroute.planner.Planner.export_table` (any version of
    :data:`divroute.schema.TABLE_VERSIONS`; see :mod:`divroute.schema`)."""
    t = read_table(path)
    try:
        return RoutingTable(t.points, t.coords, t.indptr, t.indices, t.edges, t.polylines,
                            t.divergence, t.augmented, segment_lengths=t.segment_lengths,
                            domain=t.domain)
    except (ModelFileError, ParameterError, ValueError, IndexError, TypeError) as exc:
        raise ModelFileError(f"{path}: corrupt routing table ({exc})") from exc


# --------------------------------------------------------------------------- with a mesh

def mesh_geodesic(mesh, a: int, b: int) -> NDArray[np.int64]:
    """Vertices of the shortest mesh-graph path from vertex a to vertex b."""
    from scipy.sparse.csgraph import dijkstra

    # Strategy: Dijkstra stopped at a distance limit explores only a ball around a; the paths
    # inside the limit are exactly those of the full search. Start at twice the straight
    # distance (plus a few edges) and double until b is reached.
    A = mesh.adjacency
    straight = float(np.linalg.norm(mesh.vertices[a] - mesh.vertices[b]))
    limit = 2.0 * straight + 4.0 * float(A.data.mean())
    total = float(A.data.sum())
    while True:
        dist, pred = dijkstra(A, indices=int(a), return_predecessors=True,
                              limit=limit if limit < total else np.inf)
        if np.isfinite(dist[b]) or limit >= total:
            break
        limit *= 2.0
    if not np.isfinite(dist[b]):
        raise NoPathError(f"mesh vertices {a} and {b} are not connected")
    path = [int(b)]
    while path[-1] != a:
        path.append(int(pred[path[-1]]))
    return np.asarray(path[::-1], dtype=np.int64)


def _check_own_vertices(points, vert, mesh) -> None:
    """Where the graph could not join its sites: sites whose geodesics start at one mesh
    vertex are named (the geodesic Voronoi graph gives one of them no cell; the error said
    'not joined by the graph' in a connected domain)."""
    u, first, inv = np.unique(vert, return_index=True, return_inverse=True)
    if len(u) == len(vert):
        return
    b = int(np.flatnonzero(first[inv.ravel()] != np.arange(len(vert)))[0])
    a = int(first[inv.ravel()[b]])
    spacing = mesh.info.get("spacing")
    near = f" (the mesh's spacing is about {spacing:.3g})" if spacing else ""
    raise ParameterError(
        f"sites {a} {point_text(*points[a])} and {b} {point_text(*points[b])}, "
        f"{float(np.hypot(*(points[a] - points[b]))):.3g} apart, fall on the same mesh vertex"
        f"{near}: give sites farther apart, or build a finer mesh (more vertices)")


def make_site_graph(mesh, domain, coordinates, div, sites, *, method: str = "fps",
                    seed: int = 0, coordinates_at,
                    segment_lengths=None, initial: str = "voronoi") -> SiteGraph:
    """Choose sites (a count with ``method`` "fps" or "random", or (m, 2) points) and build
    the augmented routing graph of :mod:`divroute.sitegraph` on the initial graph
    ``initial``: "voronoi" (the geodesic Voronoi dual on the mesh, the default) or
    "delaunay" (the straight Delaunay edges inside the domain, the paper's)."""
    from .sitegraph import (
        INITIAL_GRAPHS,
        SITE_METHODS,
        build_site_graph,
        check_site_count,
        check_sites,
        farthest_point_sites,
        random_sites,
    )

    if initial not in INITIAL_GRAPHS:
        raise ParameterError(f"initial graph must be one of {', '.join(INITIAL_GRAPHS)}, got "
                             f"{initial!r}")
    chosen = isinstance(sites, (int, np.integer)) and not isinstance(sites, bool)
    if chosen:
        m = check_site_count(sites)
        interior = int(np.count_nonzero(~mesh.is_boundary))
        if m > interior:
            raise ParameterError(f"sites: {m} sites exceed the {interior} interior mesh vertices")
        if method == "fps":
            vert = farthest_point_sites(mesh, domain, m)
        elif method == "random":
            vert = random_sites(mesh, m, seed)
        else:
            raise ParameterError(f"site method must be one of {', '.join(SITE_METHODS)}, got "
                                 f"{method!r}")
        points = mesh.vertices[vert]
        C = coordinates[vert]
    else:
        points = check_sites(sites, domain)
        C = coordinates_at(points)
        tri, W = mesh.locate(points)
        # The nearest interior corner of each site's triangle carries its geodesics.
        vert = mesh.nearest_interior_corner(tri, W)
    C = np.maximum(C, np.finfo(np.float32).tiny)

    from .graphroute import vertex_catchment, voronoi_edges
    from .navmesh import coarse_triangulation
    from .taut import leaving_segment, taut

    nav = coarse_triangulation(mesh)
    # Straight edges are tested on the domain's own rings, with only rounding's slack (a
    # trace through their triangulation, microseconds a segment; a shapely test on a polygon
    # with thousands of holes took milliseconds).
    exact = coarse_triangulation(domain, departure=0.0)

    def sees(P, Q):
        return np.array([leaving_segment(exact, np.stack([p, q])) < 0 for p, q in zip(P, Q)],
                        dtype=bool).reshape(len(P))

    def pulled(path):
        # A mesh path zig-zags along mesh edges; stored taut, the edge is the shortest path
        # between the sites that goes around the obstacles the same way.
        return taut(nav, path)[0]

    # The sites' catchment, and its Voronoi dual (the initial graph unless "delaunay").
    t0 = time.perf_counter()
    catch, dist = vertex_catchment(mesh, vert, distances=True)
    voronoi = None
    if initial == "voronoi":
        E0, paths, _ = voronoi_edges(mesh, points, catch, dist)
        voronoi = (E0, [pulled(q) for q in paths])
    voronoi_seconds = time.perf_counter() - t0

    def geodesics(pairs):
        if voronoi is not None:
            E0, polys = voronoi
            return [pulled(q) for q in graph_paths(len(points), E0, polys, pairs)]
        return [pulled(np.concatenate([points[[a]], mesh.vertices[path], points[[b]]]))
                for (a, b), path in zip(pairs, mesh_geodesics(mesh, vert, pairs))]

    try:
        g = build_site_graph(points, C, div, inside=sees, geodesics=geodesics,
                             initial=voronoi, vertices=vert,
                             segment_lengths=segment_lengths)
    except NoPathError:
        _check_own_vertices(points, vert, mesh)  # the likely cause, named
        raise
    g.catchment = catch
    g.stats["voronoi_seconds"] = voronoi_seconds
    return g


def graph_paths(m: int, edges, polylines, pairs) -> list[NDArray[np.float64]]:
    """For each (a, b) in ``pairs``, the shortest path from site a to site b through a graph
    of m sites whose edges (e, 2) follow ``polylines`` (from the edge's first site), as one
    polyline: the edges' polylines joined.  One Dijkstra on the site graph (lengths: the
    polylines') per site that starts a pair.

    Raises
    ------
    NoPathError
        If the graph does not join a pair."""
    from scipy.sparse.csgraph import dijkstra

    E = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    A = length_graph(m, E, polylines)
    which = {}
    for i, (a, b) in enumerate(E.tolist()):
        which[(a, b)] = (i, False)
        which[(b, a)] = (i, True)
    out: list = [None] * len(pairs)
    by_source: dict[int, list[int]] = {}
    for i, (a, _b) in enumerate(pairs):
        by_source.setdefault(int(a), []).append(i)
    for a, idx in by_source.items():
        _, pred = dijkstra(A, indices=a, return_predecessors=True)
        for i in idx:
            b = int(pairs[i][1])
            hops = [b]
            while hops[-1] != a:
                if pred[hops[-1]] < 0:
                    raise NoPathError(f"sites {a} and {b} are not joined by the graph")
                hops.append(int(pred[hops[-1]]))
            hops.reverse()
            parts = []
            for u, v in zip(hops[:-1], hops[1:]):
                e, flip = which[(u, v)]
                q = np.asarray(polylines[e], dtype=np.float64)
                parts.append((q[::-1] if flip else q)[1:] if parts else (q[::-1] if flip else q))
            out[i] = np.concatenate(parts)
    return out


def mesh_geodesics(mesh, vert, pairs) -> list[NDArray[np.int64]]:
    """The shortest mesh-graph path between sites a and b (vertex lists from ``vert[a]`` to
    ``vert[b]``) for each (a, b) in ``pairs``: one Dijkstra per site, from the site that
    appears in most pairs first, bounded by a distance limit that starts at twice the
    farthest straight distance and doubles until every target is reached."""
    from scipy.sparse.csgraph import dijkstra

    A = mesh.adjacency
    V = mesh.vertices
    total = float(A.data.sum())
    step = 4.0 * float(A.data.mean()) if A.nnz else 0.0
    todo = {i: (int(a), int(b)) for i, (a, b) in enumerate(pairs)}
    out: list = [None] * len(todo)
    while todo:
        count: dict[int, int] = {}
        for a, b in todo.values():
            count[a] = count.get(a, 0) + 1
            count[b] = count.get(b, 0) + 1
        src = max(count, key=lambda s: (count[s], -s))
        mine = {i: (b if a == src else a) for i, (a, b) in todo.items() if src in (a, b)}
        source = int(vert[src])
        targets = np.array([int(vert[t]) for t in mine.values()], np.int64)
        limit = 2.0 * float(np.linalg.norm(V[targets] - V[source], axis=1).max()) + step
        while True:
            dist, pred = dijkstra(A, indices=source, return_predecessors=True,
                                  limit=limit if limit < total else np.inf)
            if np.isfinite(dist[targets]).all() or limit >= total:
                break
            limit *= 2.0
        for i, t in mine.items():
            v = int(vert[t])
            if not np.isfinite(dist[v]):
                raise NoPathError(f"mesh vertices {source} and {v} are not connected")
            path = [v]
            while path[-1] != source:
                path.append(int(pred[path[-1]]))
            a, _b = todo.pop(i)
            # From vert[a] to vert[b] as asked: the search ran from src.
            out[i] = np.asarray(path[::-1] if a == src else path, dtype=np.int64)
    return out


def entry_site(points, p, segments_inside, *, candidates: int = CANDIDATES,
               batch: int = CANDIDATES) -> int:
    """The nearest of the ``candidates`` sites (``points``, (m, 2)) nearest point p that p
    sees, or -1: ``segments_inside(P, Q)`` tells which straight segments P[i] Q[i] stay
    inside the domain.  Graph routes (visibility on the mesh) and routing tables (on the
    domain's polygon) both enter and leave this way."""
    p = np.asarray(p, float)
    order = np.argsort(np.linalg.norm(points - p, axis=1), kind="stable")[:candidates]
    # Nearest first, in growing batches (1, 4, ``batch``, the rest): the nearest site is
    # usually visible, and one walk costs less than all the candidates' at once (0.37
    # against 0.83 ms a graph route on the office at k = 200k, point location included);
    # the answer is the same.
    lo = 0
    for hi in (1, 4, batch, len(order)):
        hi = min(hi, len(order))
        if hi > lo:
            ok = segments_inside(np.repeat(p[None], hi - lo, 0), points[order[lo:hi]])
            hit = np.flatnonzero(ok)
            if len(hit):
                return int(order[lo + hit[0]])
            lo = hi
    return -1


def _graphroute():
    """divroute.graphroute, imported on first use (it imports this module), then kept: an
    import statement in the query costs a microsecond."""
    global _GRAPHROUTE
    if _GRAPHROUTE is None:
        from . import graphroute

        _GRAPHROUTE = graphroute
    return _GRAPHROUTE


_GRAPHROUTE = None


def route_points(graph: SiteGraph, mesh, q, ws=None, nav=None) -> PathResult:
    """Start -> its site -> greedy route -> the goal's site -> goal, for query q
    (:class:`divroute.query.Query`).  A graph whose sites are mesh vertices enters and
    leaves through its catchment (:mod:`divroute.graphroute`: along mesh edges to the site
    whose mesh geodesic Voronoi region holds the point's triangle corner), with no
    visibility test.  Otherwise a point enters through the nearest of its 16 nearest sites
    that it sees (the mesh walk's :func:`divroute.walk.segments_inside`), or, seeing none,
    through the nearest site along the mesh's shortest path.  ``ws`` is the thread's
    workspace (output buffers); ``seconds`` is left to the caller's clock.

    Given the navmesh ``nav``, a route through the catchment is also pulled taut in the
    same compiled call where it can be (:func:`divroute.graphroute._route_ends_taut`): its
    ``points`` and ``length`` are then the taut path's, the route's own in ``raw_points``
    and ``raw_length`` (``raw_points is not points`` says which)."""
    gr = _graphroute()
    catch = gr.catchment_of(graph, mesh)
    found = (None if catch is None
             else gr.route_through_catchment(graph, mesh, catch, q, ws, nav))
    pulled = None
    if found is not None:  # in one compiled call, the length and count too
        pts, sites, s0, s1, length, evaluated, pulled = found
    else:
        pts, sites, s0, s1 = _route_by_sight(graph, mesh, q)
        length = polyline_length(pts)
        evaluated = int(graph.degree[sites[:-1]].sum()) + 1 if len(sites) > 1 else 1
    points, plen = pulled or (pts, length)  # unpulled: raw_points is points
    return PathResult(points, plen, len(sites) - 1, evaluated, 0, 0.0, True, "graph", sites,
                      info={"entry_site": s0, "exit_site": s1}, raw_points=pts,
                      raw_length=length)


def _route_by_sight(graph: SiteGraph, mesh, q):
    """The route of a graph without a catchment: in and out through visible sites."""
    from .walk import segments_inside

    legs = []
    ends = []
    for p, tri, W in ((q.start, q.start_tri, q.start_weights),
                      (q.goal, q.goal_tri, q.goal_weights)):
        p = np.asarray(p, float)

        on = mesh.onto_triangle(tri, p)  # a point in the sliver: from where it was located

        def inside(P, Q, tri=tri, on=on):
            return segments_inside(mesh, np.broadcast_to(on, P.shape), Q,
                                   np.full(len(P), tri, dtype=np.int64))

        s = entry_site(graph.points, p, inside)
        if s < 0:
            if graph.vertices is None:
                raise NoPathError(f"point {tuple(p)} sees no site")
            s = int(np.argmin(np.linalg.norm(graph.points - p, axis=1)))
            v = int(mesh.nearest_interior_corner(tri, W)[0])
            path = mesh_geodesic(mesh, v, int(graph.vertices[s]))
            legs.append(np.concatenate([p[None], mesh.vertices[path], graph.points[[s]]]))
        else:
            legs.append(np.stack([p, graph.points[s]]))
        ends.append(s)
    sites = route_sites(graph, ends[0], ends[1])
    middle = site_path_points(graph, sites)
    pts = np.concatenate([legs[0][:-1], middle, legs[1][::-1][1:]])
    keep = np.r_[True, np.any(np.diff(pts, axis=0) != 0, axis=1)]
    return pts[keep], sites, ends[0], ends[1]
