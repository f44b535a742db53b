"""The ground truth: the Euclidean shortest path inside the polygon (visibility graph)."""

from __future__ import annotations

from . import RouteMethod, register


def visibility_graph(model):
    from ..baselines.optimal import VisibilityGraph

    return model.engine("visibility", lambda: VisibilityGraph(model.domain,
                                                              model.segments_inside))


@register
class Optimal(RouteMethod):
    name = "optimal"
    summary = ("the Euclidean shortest path inside the polygon (visibility graph of the "
               "reflex vertices): the ground truth for lengths")
    uses_divergence = False
    tautens = False  # already the shortest path of its homotopy class (and of all)

    def prepare(self, model, opts, divergence) -> None:
        visibility_graph(model)

    def solve(self, model, q, ws, opts):
        return visibility_graph(model).route(q.start, q.goal, model.segments_inside)
