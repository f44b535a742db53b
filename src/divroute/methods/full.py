"""Baseline (CGH17): the greedy mesh walk on full Poisson-kernel coordinates, one per
boundary vertex; refused up front above a memory limit."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..coordinates import FULL_KERNEL_LIMIT
from ..errors import ResourceLimitError
from . import RouteMethod, check_memory_limit, register

#: Bytes per vertex and boundary vertex: the float32 kernel, its float64 copy and transform.
BYTES_PER_ENTRY = 20


def full_kernel_bytes(model) -> int:
    return BYTES_PER_ENTRY * model.n_vertices * len(model.mesh.boundary)


@dataclasses.dataclass(frozen=True)
class FullOptions:
    #: Refuse (ResourceLimitError, with the estimate) above this many bytes; None: no limit.
    memory_limit: float | None = FULL_KERNEL_LIMIT

    def __post_init__(self):
        object.__setattr__(self, "memory_limit", check_memory_limit(self.memory_limit))


@register
class Full(RouteMethod):
    name = "full"
    summary = "baseline (CGH17): the greedy walk on full Poisson-kernel coordinates"
    Options = FullOptions

    def prepare(self, model, opts, divergence) -> None:
        from ..coordinates import full_poisson_kernel
        from ..descent import MeshDescent

        def make():
            K = full_poisson_kernel(model.solver(), memory_limit=None)
            return MeshDescent(model.mesh, np.ascontiguousarray(K, dtype=np.float64),
                               engine_name="full")

        if model.peek_engine("full") is None:
            need = full_kernel_bytes(model)
            limit = opts.memory_limit
            if limit is not None and need > limit:
                k, b = model.n_vertices, len(model.mesh.boundary)
                raise ResourceLimitError(
                    f"full coordinates need about {need / 2**30:.2f} GiB here ({k:,} vertices "
                    f"x {b:,} boundary vertices), over the limit of {limit / 2**30:.2f} GiB")
        engine = model.engine("full", make)
        if divergence.transform is not None:
            engine.transform(divergence)

    def solve(self, model, q, ws, opts):
        engine = model.peek_engine("full")
        tri = model.mesh.triangles[q.goal_tri]
        y = np.maximum(q.goal_weights @ engine.Phi[tri], 1e-38)
        return engine.route_mesh(q.with_target(y), ws)

    def evaluated_vertices(self, model, ws, result):
        return ws.touched("full")
