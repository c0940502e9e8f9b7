"""Eye-light integrator: a preview shading that exercises both ray queries.

Each camera ray's first hit is shaded by a light at the eye (``|n . w|``) plus a directional
key light tested with a shadow ray through ``scene.occluded``. Colour is the material's
albedo (a palette colour for shapes without a material) plus the radiance of area emitters;
the BSDFs themselves arrive with the path tracer. The first-hit
G-buffer channels (albedo, normal, depth, position, mesh id) come at no extra intersection.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

import torch

from torchrt.geometry.offset import spawn_rays
from torchrt.integrators.base import ShadingContext
from torchrt.scene.scene import Scene

__all__ = ["PALETTE", "EyeLight", "shade_eyelight"]

PALETTE = torch.tensor(
    [[0.80, 0.80, 0.80], [0.85, 0.45, 0.30], [0.35, 0.55, 0.85], [0.45, 0.75, 0.40], [0.85, 0.75, 0.35],
     [0.65, 0.45, 0.75]]
)  # fmt: skip
KEY_LIGHT = (0.4, 1.0, 0.3)


def shade_eyelight(
    scene: Scene, origin: torch.Tensor, direction: torch.Tensor, forward: torch.Tensor
) -> dict[str, torch.Tensor]:
    """Shade camera rays; returns per-lane channels (N,C): color, albedo, normal, depth, position, mesh_id, emission."""
    hits = scene.trace(origin, direction)
    si = scene.interaction(origin, direction, hits)
    valid = si.valid[:, None]
    shape = si.shape_id.clamp(min=0)
    albedo = torch.where(valid, shape_albedo(scene).to(origin)[shape], torch.zeros_like(origin))
    emitted = torch.where(valid, shape_radiance(scene).to(origin)[shape], torch.zeros_like(origin))
    # Face the shading normal towards the viewer.
    ns = torch.where(((si.ns * direction).sum(1, keepdim=True) > 0), -si.ns, si.ns)
    n = torch.where(((si.n * direction).sum(1, keepdim=True) > 0), -si.n, si.n)
    eye = (ns * -direction).sum(1, keepdim=True).clamp(min=0)
    key = torch.nn.functional.normalize(torch.tensor([KEY_LIGHT], dtype=origin.dtype, device=origin.device), dim=1)
    key = key.expand_as(origin)
    cos_key = (ns * key).sum(1, keepdim=True).clamp(min=0)
    lit = si.valid & ((n * key).sum(1) > 0)
    so, sd = spawn_rays(si.p, n, key)
    shadowed = scene.occluded(so, sd) & lit
    visible = (lit & ~shadowed)[:, None]
    sky = torch.tensor([[0.05, 0.06, 0.08]], dtype=origin.dtype, device=origin.device).expand_as(origin)
    color = torch.where(valid, albedo * (0.25 * eye + 0.75 * cos_key * visible) + emitted, sky)
    depth = ((si.p - origin) * forward).sum(1, keepdim=True)
    depth = torch.where(valid, depth, torch.full_like(depth, float("inf")))
    return {
        "color": color,
        "albedo": albedo,
        "normal": torch.where(valid, ns, torch.zeros_like(ns)),
        "depth": depth,
        "position": si.p,
        "mesh_id": si.shape_id[:, None].to(origin.dtype),
        "emission": emitted,
    }


def shape_albedo(scene: Scene) -> torch.Tensor:
    """(S,3) preview colour per shape: its material's albedo, or a palette colour without one."""
    n = max(len(scene.shape_names), 1)
    rows = [
        m.albedo if m is not None else PALETTE[i % PALETTE.shape[0]]
        for i, m in enumerate(scene.materials[:n] or [None])
    ]
    return torch.stack(rows).float()


def shape_radiance(scene: Scene) -> torch.Tensor:
    """(S,3) radiance of each shape's area emitter (0 where it has none)."""
    rows = [
        e.params["radiance"] if e is not None else torch.zeros(3)
        for e in (scene.shape_emitters[: max(len(scene.shape_names), 1)] or [None])
    ]
    return torch.stack(rows).float()


class EyeLight:
    """The ``eyelight`` preview integrator (no options)."""

    name = "eyelight"
    options: Mapping[str, object] = MappingProxyType({})
    splits_indirect = False

    def prepare(self, scene: Scene, options: object, spp: int, track_indirect: bool) -> None:
        """Nothing to prepare."""
        return None

    def shade(
        self, ctx: ShadingContext, origins: torch.Tensor, directions: torch.Tensor, pixel: torch.Tensor,
        index: torch.Tensor,
    ) -> dict[str, torch.Tensor]:  # fmt: skip
        """:func:`shade_eyelight` of the camera rays."""
        return shade_eyelight(ctx.scene, origins, directions, ctx.forward)

