"""The ground truth: the Euclidean shortest path inside the exact domain polygon (Polyanya
over the constrained Delaunay triangulation of the domain's own rings), refused up front
above a memory limit."""

from __future__ import annotations

import dataclasses

from ..errors import ResourceLimitError
from . import RouteMethod, check_memory_limit, register

#: Default memory limit of the exact method, in bytes: the engine's estimate is refused up
#: front above it, and a query whose search nodes would pass it stops with the count.
OPTIMAL_LIMIT = 2 * 2**30


def exact_engine(model):
    """The model's :class:`~divroute.baselines.polyanya.Polyanya` engine, built once on the
    planner's navmesh: the triangulation of the domain's own rings, which the tautening
    shares (the departure it allows is the tautening's, and Polyanya has its own
    tolerance)."""
    from ..baselines.polyanya import Polyanya

    return model.engine("polyanya", lambda: Polyanya(model.navmesh()))


@dataclasses.dataclass(frozen=True)
class OptimalOptions:
    #: Bytes: the engine's estimate (about 1 kB a polygon vertex) is refused up front above
    #: it, with the estimate; a query stops when its search nodes would pass it.
    #: None: no limit.
    memory_limit: float | None = OPTIMAL_LIMIT

    def __post_init__(self):
        object.__setattr__(self, "memory_limit", check_memory_limit(self.memory_limit))


@register
class Optimal(RouteMethod):
    name = "optimal"
    summary = ("the Euclidean shortest path inside the polygon (Polyanya on its "
               "triangulation): the ground truth for lengths")
    Options = OptimalOptions
    uses_divergence = False
    tautens = False  # already the shortest path of its homotopy class (and of all)

    def prepare(self, model, opts, divergence) -> None:
        from ..baselines.polyanya import engine_bytes, size_text

        if model.peek_engine("polyanya") is None:
            need = engine_bytes(model.domain)
            limit = opts.memory_limit
            if limit is not None and need > limit:
                n = sum(len(L) for L in model.domain.loops)
                raise ResourceLimitError(
                    f"the exact method needs about {size_text(need)} here ({n:,} polygon "
                    f"vertices), over the limit of {size_text(limit)}")
        exact_engine(model)

    def solve(self, model, q, ws, opts):
        engine = model.peek_engine("polyanya")
        scratch = ws.cached("polyanya", engine.scratch)
        return engine.route(q.start, q.goal, scratch=scratch, memory_limit=opts.memory_limit)
