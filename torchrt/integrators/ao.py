"""Ambient occlusion: the fraction of the hemisphere above each first hit that is open.

``AO(p) = 1/pi * integral over the hemisphere of V(p, w) cos(theta) dw``, estimated with
``V cos / (pi pdf)``: with cosine-weighted sampling (``pdf = cos / pi``) each sample is just the
visibility; with uniform sampling (``pdf = 1 / 2pi``) it is ``2 V cos``. Both are unbiased;
the cosine estimator has lower variance (lesson L1). Visibility is tested up to
``max_distance`` with ``scene.occluded`` from an offset origin.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import torch

from torchrt.geometry.frame import local_to_world
from torchrt.geometry.offset import spawn_rays
from torchrt.integrators.base import ShadingContext
from torchrt.sampling.samplers import CAMERA_DIMENSIONS
from torchrt.sampling.warps import (
    square_to_cosine_hemisphere,
    square_to_cosine_hemisphere_pdf,
    square_to_uniform_hemisphere,
    square_to_uniform_hemisphere_pdf,
)
from torchrt.scene.scene import Scene

__all__ = ["AO_SAMPLING", "AmbientOcclusion", "check_ao_options", "shade_ao"]

AO_SAMPLING = ("cosine", "uniform")


def check_ao_options(max_distance: float, ao_sampling: str) -> None:
    """Raise ValueError for an unknown ``ao_sampling`` or a ``max_distance`` that is not > 0."""
    if ao_sampling not in AO_SAMPLING:
        raise ValueError(f"unknown ao_sampling {ao_sampling!r}; available: {', '.join(AO_SAMPLING)}")
    if not max_distance > 0:
        raise ValueError(f"max_distance must be > 0, got {max_distance}")


def shade_ao(
    scene: Scene,
    origin: torch.Tensor,
    direction: torch.Tensor,
    forward: torch.Tensor,
    u: torch.Tensor,
    max_distance: float = math.inf,
    ao_sampling: str = "cosine",
) -> dict[str, torch.Tensor]:
    """AO of camera rays; returns per-lane channels (N,C): color (AO as grey), albedo, normal, depth, position, mesh_id.

    ``u`` (N,2) are the bounce's sample values (from the render's sampler).

    Raises:
        ValueError: an unknown ``ao_sampling`` or a ``max_distance`` that is not > 0.
    """
    check_ao_options(max_distance, ao_sampling)
    hits = scene.trace(origin, direction)
    si = scene.interaction(origin, direction, hits)
    valid = si.valid
    # Both normals on the side the camera ray came from.
    n = torch.where(((si.n * direction).sum(1, keepdim=True) > 0), -si.n, si.n)
    ns = torch.where(((si.ns * n).sum(1, keepdim=True) < 0), -si.ns, si.ns)
    if ao_sampling == "cosine":
        local = square_to_cosine_hemisphere(u.to(origin.dtype))
        pdf = square_to_cosine_hemisphere_pdf(local)
    else:
        local = square_to_uniform_hemisphere(u.to(origin.dtype))
        pdf = square_to_uniform_hemisphere_pdf(local)
    wi = local_to_world(local, ns)
    cos = local[:, 2]
    # Directions below the geometric surface see the surface itself: they count as occluded.
    above = valid & ((wi * n).sum(1) > 0) & (pdf > 0)
    so, sd = spawn_rays(si.p, n, wi)
    t_max = torch.full_like(cos, max_distance)
    blocked = scene.occluded(so, sd, t_max)
    weight = torch.where(above & ~blocked, cos / (math.pi * pdf.clamp(min=1e-30)), torch.zeros_like(cos))
    ao = weight[:, None].expand(-1, 3)
    depth = ((si.p - origin) * forward).sum(1, keepdim=True)
    return {
        "color": torch.where(valid[:, None], ao, torch.zeros_like(ao)),
        "albedo": torch.where(valid[:, None], torch.ones_like(ao), torch.zeros_like(ao)),
        "normal": torch.where(valid[:, None], ns, torch.zeros_like(ns)),
        "depth": torch.where(valid[:, None], depth, torch.full_like(depth, math.inf)),
        "position": si.p,
        "mesh_id": si.shape_id[:, None].to(origin.dtype),
    }


class AmbientOcclusion:
    """The ``ao`` integrator: options ``max_distance`` (default inf) and ``ao_sampling`` (cosine or uniform)."""

    name = "ao"
    options: Mapping[str, object] = {"max_distance": math.inf, "ao_sampling": "cosine"}
    splits_indirect = False

    def prepare(self, scene: Scene, options: Mapping[str, object], spp: int, track_indirect: bool) -> dict:
        """The options as given (checked here; the defaults are :func:`shade_ao`'s)."""
        check_ao_options(float(options.get("max_distance", math.inf)), str(options.get("ao_sampling", "cosine")))  # type: ignore[arg-type]
        return dict(options)

    def shade(
        self, ctx: ShadingContext, origins: torch.Tensor, directions: torch.Tensor, pixel: torch.Tensor,
        index: torch.Tensor,
    ) -> dict[str, torch.Tensor]:  # fmt: skip
        """AO with the bounce's sample values from the render's sampler (the dimensions after the camera's)."""
        u = ctx.sampler.get_2d(pixel, index, CAMERA_DIMENSIONS)
        return shade_ao(ctx.scene, origins, directions, ctx.forward, u, **ctx.state)

