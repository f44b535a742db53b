"""Baseline: harmonic potential descent (Green's function of the pre-factored Laplacian, or
a fresh solve), in log space by default."""

from __future__ import annotations

import dataclasses

from .._validate import check_bool, check_choice
from . import RouteMethod, register


def harmonic_engine(model):
    from ..baselines.harmonic import HarmonicPlanner

    return model.engine("harmonic", lambda: HarmonicPlanner(model.mesh, model.solver()))


@dataclasses.dataclass(frozen=True)
class HarmonicOptions:
    #: ``"green"``: the Green's function from the factor the build made; ``"fresh"``: a
    #: new Dirichlet solve with the goal as the sink.
    variant: str = "green"
    #: Descend ``-log G`` rather than the potential itself: no plateau where the potential
    #: rounds to 1, though G itself underflows below 1e-308 in long narrow passages
    #: (:mod:`divroute.baselines.harmonic`).
    log_space: bool = True

    def __post_init__(self):
        from ..baselines.harmonic import VARIANTS  # scipy.sparse: only where it is used

        # Kept in the plain type: a result's info and stats() carry it (np.True_ was dropped).
        object.__setattr__(self, "log_space", check_bool(self.log_space, "log_space"))
        check_choice(self.variant, "variant", VARIANTS)


@register
class Harmonic(RouteMethod):
    name = "harmonic"
    summary = "baseline: harmonic potential descent (options variant, log_space)"
    Options = HarmonicOptions
    uses_divergence = False

    def prepare(self, model, opts, divergence) -> None:
        harmonic_engine(model)

    def solve(self, model, q, ws, opts):
        return harmonic_engine(model).route(q, variant=opts.variant, log_space=opts.log_space)

    def evaluated_vertices(self, model, ws, result):
        import numpy as np

        return np.arange(model.n_vertices)
