"""Baseline (CLL*16): best-first search on diffusion-map distances (18 eigenvectors)."""

from __future__ import annotations

from . import RouteMethod, register


def diffusion_map(model):
    from ..baselines.diffusion import DiffusionMap

    return model.engine("diffusion", lambda: DiffusionMap(model.mesh, model.domain.width))


@register
class Diffusion(RouteMethod):
    name = "diffusion"
    summary = "baseline: diffusion-map best-first search (18 eigenvectors)"
    uses_divergence = False

    def prepare(self, model, opts, divergence) -> None:
        diffusion_map(model)

    def solve(self, model, q, ws, opts):
        return diffusion_map(model).route(q)

    def evaluated_vertices(self, model, ws, result):
        return result.info["evaluated_vertices"]
