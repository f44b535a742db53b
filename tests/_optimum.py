"""The exact shortest path that taut paths are measured against, shared by the taut tests
and the property tests: on the loops the navmesh triangulates (the mesh's simplified rings),
which are the domain's own rings unless the mesh dropped vertices within 1 % of its spacing
of a straight line."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import LineString, Point

import divroute
from divroute.baselines.optimal import VisibilityGraph


def covering(domain):
    """The domain grown by 1e-9 of its diameter (the tests' exact segment check)."""
    poly = domain.to_shapely().buffer(1e-9 * domain.diameter)
    shapely.prepare(poly)
    return poly


def inside(poly, P):
    geom = Point(P[0]) if len(P) < 2 else LineString(P)
    return bool(poly.covers(geom))


def loops_domain(mesh):
    L = mesh.loops.loops
    return divroute.Domain(L[0], list(L[1:]))


def same_loops(planner):
    D, L = planner.domain.loops, planner.mesh.loops.loops
    return len(D) == len(L) and all(a.shape == b.shape and np.array_equal(a, b)
                                    for a, b in zip(D, L))


class Optimal:
    """The exact shortest path on the loops the navmesh triangulates (the planner's own
    ``optimal`` where they are the domain's rings)."""

    def __init__(self, planner):
        self.planner = planner
        self.same = same_loops(planner)
        if not self.same:
            dom = loops_domain(planner.mesh)
            poly = covering(dom)
            self.inside = lambda P, Q: shapely.covers(
                poly, shapely.linestrings(np.stack([P, Q], axis=1)))
            self.vg = VisibilityGraph(dom, self.inside)

    def __call__(self, a, b):
        if self.same:
            return self.planner.route(a, b, method="optimal")
        return self.vg.route(a, b, self.inside)
