"""Baselines: Dijkstra and A* (Euclidean heuristic) on the same mesh graph."""

from __future__ import annotations

from . import RouteMethod, register


def search_engine(model):
    from ..baselines.graphsearch import MeshSearch

    return model.engine("search", lambda: MeshSearch(model.mesh))


class _MeshSearch(RouteMethod):
    heuristic = False
    uses_divergence = False

    def prepare(self, model, opts, divergence) -> None:
        search_engine(model)

    def solve(self, model, q, ws, opts):
        return search_engine(model).search(q, ws, heuristic=self.heuristic)

    def evaluated_vertices(self, model, ws, result):
        return ws.touched(self.name)


@register
class Dijkstra(_MeshSearch):
    name = "dijkstra"
    summary = "baseline: shortest path on the mesh graph (Dijkstra)"


@register
class AStar(_MeshSearch):
    name = "astar"
    summary = "baseline: shortest path on the mesh graph (A*, Euclidean heuristic)"
    heuristic = True
