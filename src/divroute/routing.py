"""Greedy routing on a site graph: verification over all pairs, routes between points, and
the compact routing table a robot loads to route without the mesh (the paper's "9,000 real
values": m x n coordinates plus the adjacency)."""

from __future__ import annotations

import os
import time

import numpy as np
from numpy.typing import NDArray

from ._jit import njit
from .divergence import get_divergence
from .errors import ModelFileError, NoPathError, ParameterError
from .modelfile import load_npz, pack_list, require, save_npz, unpack_list
from .path import PathResult, polyline_length
from .sitegraph import SiteGraph, site_distances

TABLE_KIND = "routing-table"
TABLE_VERSION = 1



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
    hops = _route_all(graph.indptr, graph.indices, graph.D, s.astype(np.int64),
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
    n = _route_one(graph.indptr, graph.indices, graph.D, int(s), int(t), buf)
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
    """A self-contained routing table: sites, float32 coordinates, CSR adjacency and edge
    polylines.  ``route(s, t)`` with site indices or (x, y) points (a point enters and leaves
    through its nearest site, in a straight line)."""

    def __init__(self, points, coords, indptr, indices, edges, polylines, divergence,
                 augmented=None):
        self.points = np.asarray(points, dtype=np.float64)
        self.coords = np.asarray(coords, dtype=np.float32)
        self.divergence = get_divergence(divergence)
        self.D = site_distances(self.divergence, self.coords)
        self.graph = SiteGraph(self.points, self.coords, self.D, np.asarray(edges, np.int64),
                               np.zeros(len(edges), bool) if augmented is None else
                               np.asarray(augmented, bool), list(polylines), self.divergence)
        if not (np.array_equal(self.graph.indptr, indptr) and
                np.array_equal(self.graph.indices, indices)):
            raise ModelFileError("routing table: the adjacency does not match its edges")

    @property
    def m(self) -> int:
        return len(self.points)

    @property
    def n_values(self) -> int:
        """Real values a robot stores: coordinates plus site positions."""
        return int(self.coords.size + self.points.size)

    def _site(self, p) -> tuple[int, NDArray | None]:
        if isinstance(p, (int, np.integer)) and not isinstance(p, bool):
            if not 0 <= int(p) < self.m:
                raise ParameterError(f"site index {p} is out of range 0..{self.m - 1}")
            return int(p), None
        try:
            P = np.asarray(p, dtype=np.float64)
        except (TypeError, ValueError):
            P = np.empty(0)
        if P.shape != (2,) or not np.all(np.isfinite(P)):
            raise ParameterError(f"a route end is a site index or an (x, y) point, got {p!r}")
        return int(np.argmin(np.linalg.norm(self.points - P, axis=1))), P

    def route(self, start, goal) -> PathResult:
        t0 = time.perf_counter()
        s, ps = self._site(start)
        t, pg = self._site(goal)
        sites = route_sites(self.graph, s, t)
        pts = site_path_points(self.graph, sites)
        if ps is not None:
            pts = np.concatenate([ps[None], pts])
        if pg is not None:
            pts = np.concatenate([pts, pg[None]])
        return PathResult(pts, polyline_length(pts), len(sites) - 1, len(sites) - 1 + int(
            self.graph.degree[sites[:-1]].sum()), 0, time.perf_counter() - t0, True, "table",
            sites)

    def save(self, path):
        g = self.graph
        poly, poly_off = pack_list([np.asarray(p) for p in g.polylines])
        arrays = {"points": self.points, "coords": self.coords, "indptr": g.indptr,
                  "indices": g.indices, "edges": g.edges, "augmented": g.augmented,
                  "polylines": np.asarray(poly, float).reshape(-1, 2),
                  "polyline_offsets": poly_off}
        return save_npz(path, TABLE_KIND, TABLE_VERSION,
                        {"divergence": self.divergence.name}, arrays)

    def __repr__(self) -> str:
        return (f"<RoutingTable m={self.m} sites, n={self.coords.shape[1]} coords, "
                f"{len(self.graph.edges)} edges, {self.n_values:,} real values>")


def table_from_graph(graph: SiteGraph) -> RoutingTable:
    return RoutingTable(graph.points, graph.coords, graph.indptr, graph.indices, graph.edges,
                        graph.polylines, graph.divergence, graph.augmented)


def load_table(path) -> RoutingTable:
    """Read a routing table written by :meth:`RoutingTable.save` or
    :meth:`divroute.planner.Planner.export_table`."""
    if not isinstance(path, (str, os.PathLike)):
        raise ParameterError(f"expected a file path, got {type(path).__name__}")
    header, a = load_npz(path, TABLE_KIND, (TABLE_VERSION,))
    require(a, path, ["points", "coords", "indptr", "indices", "edges", "polylines",
                      "polyline_offsets"])
    try:
        polylines = unpack_list(a["polylines"], a["polyline_offsets"])
        return RoutingTable(a["points"], a["coords"], a["indptr"], a["indices"], a["edges"],
                            polylines, header.get("divergence", "kl"), a.get("augmented"))
    except ModelFileError:
        raise
    except (ValueError, IndexError, TypeError, KeyError, ParameterError) as exc:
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


def make_site_graph(mesh, domain, coordinates, div, sites, *, method: str = "fps",
                    seed: int = 0, segments_inside, coordinates_at) -> SiteGraph:
    """Choose sites (a count with ``method`` "fps" or "random", or (m, 2) points) and build
    the augmented Delaunay graph of :mod:`divroute.sitegraph`."""
    from .sitegraph import (
        SITE_METHODS,
        build_site_graph,
        check_sites,
        farthest_point_sites,
        random_sites,
    )

    if isinstance(sites, (int, np.integer)) and not isinstance(sites, bool):
        m = int(sites)
        if m < 2:
            raise ParameterError(f"a routing graph needs at least 2 sites, got {m}")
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
        # The nearest corner of each site's triangle carries its geodesics.
        vert = mesh.triangles[tri, np.argmax(np.where(mesh.is_boundary[mesh.triangles[tri]],
                                                      -1.0, W), axis=1)]
    C = np.maximum(C, np.finfo(np.float32).tiny)

    def inside(P, Q):
        return segments_inside(P, Q)

    def geodesic(a, b):
        path = mesh_geodesic(mesh, int(vert[a]), int(vert[b]))
        return np.concatenate([points[[a]], mesh.vertices[path], points[[b]]])

    return build_site_graph(points, C, div, inside=inside, geodesic=geodesic, vertices=vert)


def entry_site(graph: SiteGraph, p, segments_inside, *, candidates: int = 16) -> int:
    """The nearest site that sees point p (straight segment inside the domain), or -1."""
    d = np.linalg.norm(graph.points - p, axis=1)
    order = np.argsort(d)[:candidates]
    ok = segments_inside(np.repeat(np.asarray(p, float)[None], len(order), 0),
                         graph.points[order])
    hit = np.flatnonzero(ok)
    return int(order[hit[0]]) if len(hit) else -1


def route_points(graph: SiteGraph, mesh, start, goal, segments_inside) -> PathResult:
    """Start -> the nearest site that sees it -> greedy route -> the site nearest the goal
    that sees it -> goal.  A point that sees no site within its 16 nearest joins the nearest
    site along the mesh's shortest path."""
    t0 = time.perf_counter()
    legs = []
    ends = []
    for p in (start, goal):
        s = entry_site(graph, p, segments_inside)
        if s < 0:
            s = int(np.argmin(np.linalg.norm(graph.points - p, axis=1)))
            tri, W = mesh.locate(np.asarray(p, float)[None])
            v = int(mesh.triangles[tri[0]][int(np.argmax(np.where(
                mesh.is_boundary[mesh.triangles[tri[0]]], -1.0, W[0])))])
            if graph.vertices is None:
                raise NoPathError(f"point {tuple(p)} sees no site")
            path = mesh_geodesic(mesh, v, int(graph.vertices[s]))
            legs.append(np.concatenate([np.asarray(p, float)[None], mesh.vertices[path],
                                        graph.points[[s]]]))
        else:
            legs.append(np.stack([np.asarray(p, float), graph.points[s]]))
        ends.append(s)
    sites = route_sites(graph, ends[0], ends[1])
    middle = site_path_points(graph, sites)
    pts = np.concatenate([legs[0][:-1], middle, legs[1][::-1][1:]])
    keep = np.r_[True, np.any(np.diff(pts, axis=0) != 0, axis=1)]
    pts = pts[keep]
    evaluated = int(graph.degree[sites[:-1]].sum()) + 1 if len(sites) > 1 else 1
    return PathResult(pts, polyline_length(pts), len(sites) - 1, evaluated, 0,
                      time.perf_counter() - t0, True, "graph", sites,
                      info={"entry_site": ends[0], "exit_site": ends[1]})
