"""The per-lane shader of a render: camera rays, the integrator, clamping, and the luminance moments.

A lane is a (pixel, sample index) pair. :class:`Shader` turns a batch of lanes into per-lane
channels: the camera's ray for the sample's jitter and lens values (sampler dimensions 0-3; drawn
and generated in one native call when the path tracer shades natively, see
:mod:`torchrt.camera.native`), the
integrator's channels (:mod:`torchrt.integrators`), clamping of the colour (lesson L14; of the
indirect part only with ``clamp_indirect_only``), and ``moments`` (the sample's luminance and its
square, averaged per pixel by the film). Every value is a pure function of the lane, so lanes
can be shaded in any batches and order.

Non-finite samples are handled here, once, for every integrator: a lane whose colour has a NaN or
infinite channel is dropped whole (its colour, and its indirect part, become 0, before clamping)
and counted per channel in ``nonfinite``, which the film sums per pixel (pbrt-v4 and Mitsuba 3
zero such samples too, and report them). Nothing upstream zeroes a non-finite value.
"""

from __future__ import annotations

from typing import Any

import torch

from torchrt.camera.native import camera_rays
from torchrt.channels import luminance
from torchrt.film.fireflies import clamp_samples
from torchrt.integrators import ShadingContext, get_integrator
from torchrt.rendering.settings import RenderSettings
from torchrt.sampling.samplers import Sampler

__all__ = ["Shader", "drop_non_finite"]


class Shader:
    """``shader(pixel, index) -> channels`` for one render.

    Args:
        scene: the scene.
        settings: the render's :class:`~torchrt.rendering.settings.RenderSettings`.
        camera: a camera overriding the scene's, or None.

    Raises:
        ValueError: no camera, or an integrator option its integrator refuses.
    """

    def __init__(self, scene: Any, settings: RenderSettings, camera: Any = None) -> None:
        cam = camera if camera is not None else scene.camera
        if cam is None:
            raise ValueError("the scene has no camera; pass camera=PerspectiveCamera(...)")
        self.scene, self.settings, self.camera = scene, settings, cam
        self.sampler = Sampler(settings.sampler, spp=int(settings.spp), seed=settings.stream, width=cam.width,
                               height=cam.height)  # fmt: skip
        self.integrator = get_integrator(settings.integrator)
        state = self.integrator.prepare(scene, settings.options, int(settings.spp), settings.tracks_indirect)
        forward = cam.world_from_camera[:3, 2].to(device=scene.device, dtype=scene.dtype)
        self.context = ShadingContext(scene, self.sampler, forward, state)

    @property
    def num_pixels(self) -> int:
        """Pixels of the camera's image."""
        return int(self.camera.num_pixels)

    @property
    def size(self) -> tuple[int, int]:
        """``(height, width)`` of the image."""
        return int(self.camera.height), int(self.camera.width)

    def __call__(self, pixel: torch.Tensor, index: torch.Tensor) -> dict[str, torch.Tensor]:
        """Per-lane (N,C) channels of lanes ``(pixel[i], index[i])``."""
        s, scene = self.settings, self.scene
        rays = camera_rays(self.camera, self.sampler, pixel, index) if self.shading != "tensor" else None
        if rays is None:
            jitter, lens = self.sampler.get_2d(pixel, index, 0), self.sampler.get_2d(pixel, index, 2)
            rays = self.camera.generate_rays(pixel, jitter, lens)
        o, d = rays[0].to(scene.dtype), rays[1].to(scene.dtype)
        ch = self.integrator.shade(self.context, o, d, pixel, index)
        drop_non_finite(ch)
        if s.clamp is not None:
            indirect = ch.pop("indirect", None)
            if s.clamp_indirect_only and indirect is not None:
                ch["color"] = ch["color"] - indirect + clamp_samples(indirect, s.clamp, s.clamp_mode)[0]
            else:
                ch["color"] = clamp_samples(ch["color"], s.clamp, s.clamp_mode)[0]
        ch.pop("indirect", None)
        lum = luminance(ch["color"])
        ch["moments"] = torch.stack([lum, lum * lum], 1)  # averaged per pixel: E[l], E[l^2] (SVGF's moments)
        return ch

    @property
    def shading(self) -> str:
        """Which path tracer shades the lanes: ``fused``, ``staged`` or ``tensor`` (other integrators: ``tensor``)."""
        return str(getattr(self.context.state, "shading", "tensor"))


def drop_non_finite(ch: dict[str, torch.Tensor]) -> None:
    """Drop (zero) the lanes whose colour has a non-finite channel, and count them per channel in ``nonfinite``.

    ``ch`` is changed in place; ``nonfinite`` (N,3) is added only when a lane was dropped (the film
    treats an absent channel as zeros).
    """
    color = ch["color"]
    bad = ~torch.isfinite(color)
    if not bool(bad.any()):
        return
    dropped = bad.any(1, keepdim=True)
    ch["color"] = torch.where(dropped, torch.zeros_like(color), color)
    if "indirect" in ch:
        ch["indirect"] = torch.where(dropped, torch.zeros_like(ch["indirect"]), ch["indirect"])
    ch["nonfinite"] = bad.to(color.dtype)
