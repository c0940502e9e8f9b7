"""Sample blocks: the raw samples of a range of sample indices, the unit of distributed passes.

Every sample is a pure function of (pixel, sample index, dimension, seed), so blocks rendered
anywhere, in any order and batch size, merge (:func:`merge_samples`) into exactly the image of
:func:`~torchrt.rendering.render.render` with the same arguments (uniform sampling only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from torchrt.channels import RenderOutput
from torchrt.film.accumulator import Accumulator
from torchrt.rendering.render import with_motion
from torchrt.rendering.settings import RenderSettings
from torchrt.rendering.shading import Shader
from torchrt.sampling.samplers import resolve_sampler

__all__ = ["SampleBlock", "block_shader", "merge_samples", "render_samples"]

#: ``render`` arguments that sample blocks refuse (they need the whole render in one place).
_WHOLE_RENDER_ONLY = ("adaptive", "resume", "checkpoint", "callback")


@dataclass(frozen=True)
class SampleBlock:
    """The raw samples of sample indices ``start <= s < stop`` of every pixel.

    Attributes:
        start: first sample index.
        stop: one past the last.
        channels: name -> (stop - start, P, C) float32 lanes, rank-major (rank j is sample
            ``start + j`` of every pixel, pixels in raster order).
    """

    start: int
    stop: int
    channels: dict[str, torch.Tensor]


def block_shader(scene: Any, spp: int, **kwargs: Any) -> Shader:
    """The shader of a uniform render given ``render``-style keywords (checks them all).

    Raises:
        ValueError: an argument ``render`` rejects, or one of ``adaptive``, ``resume``,
            ``checkpoint``, ``callback`` (not available for sample blocks).
    """
    kwargs = dict(kwargs)
    for name in _WHOLE_RENDER_ONLY:
        if kwargs.get(name) is not None:
            raise ValueError(f"{name!r} is not available for sample blocks (uniform renders only)")
        kwargs.pop(name, None)
    kwargs.pop("checkpoint_every", None)
    kwargs.pop("progress", None)
    camera = kwargs.pop("camera", None)
    kwargs["sampler"] = resolve_sampler(kwargs.get("sampler"), scene)
    return Shader(scene, RenderSettings.from_kwargs(int(spp), **kwargs), camera)


def render_samples(scene: Any, start: int, stop: int, spp: int = 1, **kwargs: Any) -> SampleBlock:
    """Render sample indices ``[start, stop)`` of every pixel, unmerged (see :func:`merge_samples`).

    Args:
        scene: the scene.
        start: first sample index (>= 0).
        stop: one past the last (<= ``spp``).
        spp: the render's total samples per pixel (some samplers' points depend on it).
        **kwargs: ``render``'s arguments and integrator options, uniform sampling only.

    Raises:
        ValueError: a bad range, or an argument ``render`` rejects.
    """
    kwargs = dict(kwargs)
    for name in _WHOLE_RENDER_ONLY:
        if kwargs.get(name) is not None:
            raise ValueError(f"{name!r} is not available for sample blocks (uniform renders only)")
    if not 0 <= int(start) < int(stop) <= int(spp):
        raise ValueError(f"sample range must satisfy 0 <= start < stop <= spp ({spp}), got [{start}, {stop})")
    shader = block_shader(scene, spp, **kwargs)
    num = shader.num_pixels
    pix_all = torch.arange(num, device=scene.device)
    per = max(1, shader.settings.batch_lanes // num)
    parts: dict[str, list[torch.Tensor]] = {}
    for j0 in range(int(start), int(stop), per):
        ranks = range(j0, min(int(stop), j0 + per))
        lane_pix = pix_all.repeat(len(ranks))
        lane_s = torch.tensor(list(ranks), device=scene.device).repeat_interleave(num)
        for name, v in shader(lane_pix, lane_s).items():
            parts.setdefault(name, []).append(v.float().reshape(len(ranks), num, -1))
    return SampleBlock(int(start), int(stop), {k: torch.cat(v) for k, v in parts.items()})


def merge_samples(scene: Any, blocks: list[SampleBlock], spp: int = 1, **kwargs: Any) -> RenderOutput:
    """Merge sample blocks (any order given; merged by sample index) into the RenderOutput of ``render``.

    Raises:
        ValueError: blocks that overlap or leave a gap in ``[0, spp)``.
    """
    shader = block_shader(scene, spp, **kwargs)
    blocks = sorted(blocks, key=lambda b: b.start)
    edge = 0
    for b in blocks:
        if b.start != edge:
            raise ValueError(f"sample blocks must tile [0, {spp}) without gaps or overlaps; got [{b.start}, {b.stop})")
        edge = b.stop
    if edge != int(spp):
        raise ValueError(f"sample blocks cover [0, {edge}) of [0, {spp})")
    height, width = shader.size
    num = shader.num_pixels
    acc = Accumulator(num, scene.device, outliers=shader.settings.outliers, size=(height, width))
    pix = torch.arange(num, device=scene.device)
    for b in blocks:
        for j in range(b.stop - b.start):
            idx = torch.full((num,), b.start + j, dtype=torch.int64, device=scene.device)
            acc.add(pix, idx, {k: v[j].to(scene.device) for k, v in b.channels.items()})
    acc.passes = 1
    return with_motion(acc.output(height, width), scene, shader.camera)
