"""Greedy routing on the augmented Delaunay graph of m sites (paper section 7)."""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from . import RouteMethod, register


def _route_points():
    """divroute.routing.route_points, imported on first use (routing imports the model
    file's schema, which a model without a graph never needs)."""
    global _ROUTE_POINTS
    if _ROUTE_POINTS is None:
        from ..routing import route_points

        _ROUTE_POINTS = route_points
    return _ROUTE_POINTS


_ROUTE_POINTS = None


@register
class GraphRouting(RouteMethod):
    name = "graph"
    summary = ("greedy routing on the augmented Delaunay graph of the sites: no priority "
               "queue, guaranteed to arrive")

    def check(self, model, divergence) -> None:
        g = model.require_graph()
        if not (divergence is g.divergence or divergence.transform
                and divergence.name == g.divergence.name):
            raise ParameterError(f"the routing graph was built for divergence "
                                 f"{g.divergence.name!r}, not {divergence.name!r}: rebuild it "
                                 f"with build_graph(m, divergence=...)")

    def solve(self, model, q, ws, opts):
        return _route_points()(model.graph, model.mesh, q, ws)

    def solve_taut(self, model, q, ws, opts, nav):
        if type(self).solve is not GraphRouting.solve:  # a subclass's own solve: as it says
            return super().solve_taut(model, q, ws, opts, nav)
        r = _route_points()(model.graph, model.mesh, q, ws, nav)
        return r, r.raw_points is not r.points

    def evaluated_vertices(self, model, ws, result):
        g = model.graph
        hops = result.vertices
        if g is None or not len(hops):
            return np.zeros(0, np.int64)
        # The sites whose distance the greedy steps compared: every neighbour of every site
        # left on the way, and the sites themselves.
        return np.unique(np.concatenate([hops] + [g.neighbours(int(s)) for s in hops[:-1]]))
