"""The paper's own walks on the dense mesh: the greedy mesh walk and continuous descent."""

from __future__ import annotations

import dataclasses

from .._validate import check_int
from ..errors import ParameterError
from . import RouteMethod, register

#: The most moves a descent may be given (the compiled trace's counters are 64-bit).
MAX_STEPS = 10**15


def mesh_engine(model):
    """The lazy float64 distance engine (:class:`divroute.descent.MeshDescent`) of a model,
    shared by ``mesh`` and ``descent``."""
    from ..descent import MeshDescent

    return model.engine("descent", lambda: MeshDescent(
        model.mesh, model.coordinates, model.partition.segment_lengths))


def prepare_walk(model, divergence) -> None:
    """The engine and its float64 transform for this divergence (k x n, built once)."""
    engine = mesh_engine(model)
    if divergence.transform is not None:
        engine.transform(divergence)


@register
class MeshWalk(RouteMethod):
    name = "mesh"
    summary = ("greedy descent on the mesh graph, distances computed lazily; discrete "
               "local minima escaped by best-first search")

    def prepare(self, model, opts, divergence) -> None:
        prepare_walk(model, divergence)

    def solve(self, model, q, ws, opts):
        return mesh_engine(model).route_mesh(q, ws)

    def solve_taut(self, model, q, ws, opts, nav):
        if type(self).solve is not MeshWalk.solve:  # a subclass's own solve: as it says
            return super().solve_taut(model, q, ws, opts, nav)
        r = mesh_engine(model).route_mesh(q, ws, nav)
        return r, r.raw_points is not r.points

    def evaluated_vertices(self, model, ws, result):
        return ws.touched("mesh")


@dataclasses.dataclass(frozen=True)
class DescentOptions:
    #: Moves before the walk finishes with the greedy mesh walk (default: 20 sqrt(t) + 1000).
    max_steps: int | None = None

    def __post_init__(self):
        object.__setattr__(self, "max_steps", check_int(self.max_steps, "max_steps", minimum=1,
                                                        allow_none=True))
        if self.max_steps is not None and self.max_steps > MAX_STEPS:
            raise ParameterError(f"max_steps must be at most {MAX_STEPS:,} (the compiled "
                                 f"trace counts in 64 bits), got {self.max_steps:,}")


@register
class Descent(RouteMethod):
    name = "descent"
    summary = ("continuous gradient descent across triangles (exact per-triangle gradients, "
               "convex line searches, saddles escaped)")
    Options = DescentOptions

    def prepare(self, model, opts, divergence) -> None:
        prepare_walk(model, divergence)

    def solve(self, model, q, ws, opts):
        return mesh_engine(model).route_descent(q, ws, max_steps=opts.max_steps)
