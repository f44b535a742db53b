"""Dijkstra and A* (Euclidean heuristic) on the dense mesh graph, counting N.

N is the number of vertices whose distance was computed: every vertex that received a
tentative distance (was pushed on the heap) before the goal was settled.  Ties in the heap
are broken first-in first-out, as networkx does, so N matches ``networkx.astar_path`` with a
counting heuristic exactly (tested).
"""

from __future__ import annotations

import heapq

import numpy as np
from numpy.typing import NDArray

from .._jit import njit
from ..errors import NoPathError
from ..path import PathResult, polyline_length
from ..query import Query, Workspace


@njit
def _search(indptr, indices, weights, V, sources, source_cost, goals, goal_cost, gx, gy,
            use_h, dist, stamp, parent, qid):
    """Multi-source, multi-goal A* (Dijkstra when use_h is False).

    The sources start at ``source_cost`` (the straight leg from the start point), a goal is
    finished when popped with ``goal_cost`` added (its straight leg to the goal point).
    Returns (best goal, its total cost, N).
    """
    # The heuristic is the straight distance to the goal point (gx, gy): admissible and
    # consistent, since any remaining path runs through a goal corner and then straight on.
    heap = [(0.0, 0, 0)]
    heap.pop()
    counter = 0
    n_eval = 0
    for i in range(len(sources)):
        s = sources[i]
        dist[s] = source_cost[i]
        stamp[s] = qid
        parent[s] = -1
        n_eval += 1
        h = 0.0
        if use_h:
            h = np.sqrt((V[s, 0] - gx) ** 2 + (V[s, 1] - gy) ** 2)
        heapq.heappush(heap, (dist[s] + h, counter, s))
        counter += 1
    best = -1
    best_cost = np.inf
    while len(heap) > 0:
        f, _, v = heapq.heappop(heap)
        if f >= best_cost:
            break
        dv = dist[v]
        h_v = 0.0
        if use_h:
            h_v = np.sqrt((V[v, 0] - gx) ** 2 + (V[v, 1] - gy) ** 2)
        if f > dv + h_v + 1e-12 * (1.0 + f):
            continue  # a stale entry
        for gi in range(len(goals)):
            if goals[gi] == v and dv + goal_cost[gi] < best_cost:
                best_cost = dv + goal_cost[gi]
                best = v
        for p in range(indptr[v], indptr[v + 1]):
            u = indices[p]
            nd = dv + weights[p]
            if stamp[u] != qid or nd < dist[u]:
                if stamp[u] != qid:
                    n_eval += 1
                stamp[u] = qid
                dist[u] = nd
                parent[u] = v
                h = 0.0
                if use_h:
                    h = np.sqrt((V[u, 0] - gx) ** 2 + (V[u, 1] - gy) ** 2)
                heapq.heappush(heap, (nd + h, counter, u))
                counter += 1
    return best, best_cost, n_eval


class MeshSearch:
    """Dijkstra / A* on a mesh's edge graph with Euclidean edge lengths.

    Read-only: the graph is the mesh topology's CSR, the per-query scratch comes from the
    caller's :class:`Workspace` (under the key "astar" or "dijkstra").
    """

    def __init__(self, mesh) -> None:
        self.mesh = mesh
        T = mesh.topology
        self.indptr, self.indices, self.weights = T.indptr, T.indices, T.lengths

    def search(self, q: Query, ws: Workspace, *, heuristic: bool) -> PathResult:
        """The shortest path start -> (a corner of the start triangle) -> mesh edges -> (a
        corner of the goal triangle) -> goal; straight legs inside the two triangles
        (``seconds`` is left to the caller's clock)."""
        V, F = self.mesh.vertices, self.mesh.triangles
        start, goal = np.asarray(q.start, float), np.asarray(q.goal, float)
        s_vert, g_vert = F[q.start_tri].astype(np.int64), F[q.goal_tri].astype(np.int64)
        s_cost = np.linalg.norm(V[s_vert] - start, axis=1)
        g_cost = np.linalg.norm(V[g_vert] - goal, axis=1)
        name = "astar" if heuristic else "dijkstra"
        qid = ws.new_query(name)
        best, cost, n_eval = _search(self.indptr, self.indices, self.weights, V, s_vert, s_cost,
                                     g_vert, g_cost, float(goal[0]), float(goal[1]),
                                     bool(heuristic), ws.dist, ws.stamp, ws.parent, qid)
        if best < 0:
            raise NoPathError(f"no path from {tuple(start)} to {tuple(goal)}")
        path = [int(best)]
        while ws.parent[path[-1]] >= 0:
            path.append(int(ws.parent[path[-1]]))
        verts = np.asarray(path[::-1], dtype=np.int64)
        P = np.concatenate([start[None], V[verts], goal[None]])
        return PathResult(P, polyline_length(P), len(verts) - 1, int(n_eval), 0, 0.0, True,
                          name, verts, info={"cost": float(cost)})


def reference_search(adjacency: dict, V: NDArray, sources: dict, goals: dict, goal_point,
                     heuristic: bool):
    """Plain-Python twin (FIFO ties), for the tests: (goal vertex, cost, N)."""
    def h(v):
        return float(np.hypot(*(V[v] - goal_point))) if heuristic else 0.0

    dist, heap, counter, best, best_cost = {}, [], 0, -1, np.inf
    for s, sc in sources.items():
        dist[s] = sc
        heapq.heappush(heap, (sc + h(s), counter, s))
        counter += 1
    while heap:
        f, _, v = heapq.heappop(heap)
        if f >= best_cost:
            break
        if f > dist[v] + h(v) + 1e-12 * (1 + f):
            continue
        if v in goals and dist[v] + goals[v] < best_cost:
            best_cost, best = dist[v] + goals[v], v
        for u, w in adjacency[v]:
            nd = dist[v] + w
            if u not in dist or nd < dist[u]:
                dist[u] = nd
                heapq.heappush(heap, (nd + h(u), counter, u))
                counter += 1
    return best, best_cost, len(dist)
