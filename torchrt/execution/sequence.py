"""``torchrt.render_sequence``: the frames of an animated scene with their G-buffers and references.

This is the input of the hybrid pipeline (lesson L17; EA SEED, PICA PICA): one path per pixel
and a first-hit G-buffer per frame (``color, albedo, normal, depth, position, mesh_id,
emission, motion``), plus, on request, a converged reference of every frame made with the same
scene and an independent seed. Frames are units of :mod:`torchrt.execution`, so they run in
this process or on Ray, and with an ``out_dir`` they are written as EXRs as they complete and
skipped on a rerun (references the same way, under ``cache_dir``).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from torchrt.channels import RenderOutput, demodulate_frame
from torchrt.keys import digest

__all__ = ["FrameSequence", "irradiance", "render_sequence"]

#: Offset of the references' seed from the frames' seed: their noise is independent of the frames'.
REFERENCE_SEED_OFFSET = 7919


@dataclass(frozen=True)
class FrameSequence:
    """Rendered frames of an animation.

    Attributes:
        scene: the scene file.
        frames: frame indices.
        outputs: per frame, the RenderOutput (noisy colour and G-buffer channels).
        references: per frame, the converged colour (1,3,H,W), or None when not requested.
        reference_halves: per frame, two independent renders ``(a, b)`` of half the reference's
            samples each, whose mean is ``references`` (with ``reference_halves=True``); metrics
            that multiply ``x - a`` by ``x - b`` cancel the references' own noise.
    """

    scene: str
    frames: list[int]
    outputs: list[RenderOutput]
    references: list[torch.Tensor] | None
    reference_halves: list[tuple[torch.Tensor, torch.Tensor]] | None = None

    def channel(self, name: str) -> torch.Tensor:
        """(T,C,H,W): one channel of every frame, stacked along the batch axis."""
        return torch.cat([o[name] for o in self.outputs])


def irradiance(output: RenderOutput, eps: float = 1e-3) -> torch.Tensor:
    """(1,3,H,W) demodulated irradiance ``(color - emission) / albedo`` (:func:`torchrt.channels.demodulate_frame`).

    Where the albedo is at most ``eps`` (black surfaces, background) it is ``color - emission``,
    the light as is; ``color - emission`` is clamped at 0.
    """
    return demodulate_frame(output, eps)


def render_sequence(
    scene: str | os.PathLike[str],
    frames: range | list[int] | None = None,
    spp: int = 1,
    *,
    reference_spp: int | None = None,
    out_dir: str | os.PathLike[str] | None = None,
    cache_dir: str | os.PathLike[str] | None = None,
    backend: Any = "local",
    overrides: dict[str, Any] | None = None,
    progress: bool = True,
    seed: int = 0,
    reference_seed: int | None = None,
    reference_halves: bool = False,
    **render_kwargs: Any,
) -> FrameSequence:
    """Render the frames of an animated scene file at ``spp`` (1 by default), with references on request.

    Args:
        scene: an animated scene file (``animation`` table; a still scene has one frame).
        frames: frame indices (default: all of the scene's frames).
        spp: samples per pixel of each frame.
        reference_spp: if given, also render each frame at this many samples with the seed
            ``seed + 7919`` (independent noise), cached under ``cache_dir``.
        out_dir: write ``frame_0000.exr ...`` here as frames complete; a rerun reads them back.
        cache_dir: folder of the references (default ``~/.cache/torchrt/sequences``).
        reference_seed: the references' seed (default ``seed + 7919``); give the same one to share
            references between sequences of different ``seed``.
        reference_halves: render the reference as two independent halves of ``reference_spp / 2``
            samples (seeds ``reference_seed`` and ``reference_seed + 7919``), kept in
            ``reference_halves``; ``references`` is their mean.
        backend: ``"local"``, ``"ray"`` or a :class:`~torchrt.execution.Backend`.
        overrides: :func:`torchrt.load_scene` overrides (``resolution``, ...).
        progress: progress bars over frames.
        seed: the frames' seed (each frame also decorrelates its noise by its index).
        **render_kwargs: :func:`torchrt.render` arguments and integrator options.

    Returns:
        A :class:`FrameSequence`; every output has a ``motion`` channel (``prev_xy = xy + motion``).

    Raises:
        ValueError: frames outside the animation, or arguments :func:`torchrt.render` rejects.
    """
    from torchrt.execution.renders import render_frames
    from torchrt.scene import load_scene

    path = Path(scene)
    first = load_scene(path, **(overrides or {}))
    count = int(getattr(first, "frames", 1))
    frames = list(range(count)) if frames is None else [int(f) for f in frames]
    bad = [f for f in frames if not 0 <= f < count]
    if bad:
        raise ValueError(f"{path}: frames {bad} are outside the animation's {count} frames [0, {count})")
    outputs = render_frames(path, frames, spp, backend, out_dir=out_dir, overrides=overrides, progress=progress,
                            seed=seed, **render_kwargs)  # fmt: skip
    refs, halves = None, None
    if reference_spp is not None:
        cache = Path(cache_dir) if cache_dir is not None else Path.home() / ".cache" / "torchrt" / "sequences"
        ref_seed = seed + REFERENCE_SEED_OFFSET if reference_seed is None else int(reference_seed)
        if reference_halves and reference_spp < 2:
            raise ValueError(f"reference_halves needs reference_spp >= 2, got {reference_spp}")
        parts = [(reference_spp, ref_seed)] if not reference_halves else [
            (reference_spp // 2, ref_seed), (reference_spp - reference_spp // 2, ref_seed + REFERENCE_SEED_OFFSET)]
        rendered = []
        for part_spp, part_seed in parts:
            key = digest("sequence references", str(path.resolve()), hashlib.sha256(path.read_bytes()).hexdigest(),
                         overrides or {}, render_kwargs, part_seed, length=12)  # fmt: skip
            folder = cache / f"{path.stem}-{part_spp}spp-{key}"
            out = render_frames(path, frames, part_spp, backend, out_dir=folder, overrides=overrides,
                                progress=progress, seed=part_seed, **render_kwargs)  # fmt: skip
            rendered.append([o["color"] for o in out])
        if reference_halves:
            (n_a, _), (n_b, _) = parts
            halves = list(zip(rendered[0], rendered[1], strict=True))
            refs = [(a * n_a + b * n_b) / (n_a + n_b) for a, b in halves]
        else:
            refs = rendered[0]
    return FrameSequence(str(path), frames, outputs, refs, halves)
