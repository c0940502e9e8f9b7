"""Units of render work: a frame, or a range of sample indices of a frame, and the functions that run one.

A :class:`RenderUnit` names everything a worker needs (a scene file, the frame, the sample range
and the render arguments), so that a unit is cheap to ship and its result depends on nothing
else: every sample is a pure function of (pixel, sample index, dimension, seed), whichever
process or machine renders it.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from torchrt.channels import RenderOutput
    from torchrt.rendering.blocks import SampleBlock
    from torchrt.scene.scene import Scene

__all__ = ["RenderUnit", "render_block", "render_frame", "split_samples"]


@dataclass(frozen=True)
class RenderUnit:
    """One unit of render work: sample indices ``[start, stop)`` of every pixel of ``frame``.

    Attributes:
        scene: the scene file (an absolute path, so that a worker in another folder finds it), or
            a description of an in-memory scene when the scene travels as the ``shared`` object.
        frame: animation frame; passed both to ``load_scene(frame=...)`` and ``render(frame=...)``
            (which decorrelates the random numbers of frames).
        start: first sample index.
        stop: one past the last sample index.
        spp: the render's total samples per pixel (some samplers' points depend on it).
        options: :func:`torchrt.render` keyword arguments (``integrator``, ``sampler``, ``seed``,
            integrator options, ...), without ``frame``.
        overrides: :func:`torchrt.load_scene` overrides (``resolution``, key paths, ...) used
            when the worker loads ``scene`` itself.
    """

    scene: str
    frame: int
    start: int
    stop: int
    spp: int
    options: dict[str, Any] = field(default_factory=dict)
    overrides: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """A short readable name, e.g. ``frame0003_s0-16``."""
        return f"frame{self.frame:04d}_s{self.start}-{self.stop}"

    def key(self) -> str:
        """A stable description of the unit (sorted JSON; values JSON cannot hold appear by ``repr``)."""
        return json.dumps(asdict(self), sort_keys=True, default=repr)


def split_samples(spp: int, passes: int) -> list[tuple[int, int]]:
    """Split sample indices ``[0, spp)`` into ``passes`` contiguous ranges of near-equal length.

    Example:
        >>> split_samples(10, 3)
        [(0, 3), (3, 6), (6, 10)]

    Raises:
        ValueError: unless ``1 <= passes <= spp``.
    """
    spp, passes = int(spp), int(passes)
    if not 1 <= passes <= spp:
        raise ValueError(f"passes must be in [1, spp] = [1, {spp}], got {passes}")
    edges = [spp * i // passes for i in range(passes + 1)]
    return list(itertools.pairwise(edges))


def _scene_for(scene: Scene | None, unit: RenderUnit) -> Scene:
    if scene is not None:
        return scene
    from torchrt.scene.loader import load_scene

    return load_scene(unit.scene, frame=unit.frame, **unit.overrides)


def render_block(scene: Scene | None, unit: RenderUnit) -> SampleBlock:
    """Render the unit's sample range unmerged (:func:`torchrt.rendering.render_samples`).

    Args:
        scene: the loaded scene, or None to load ``unit.scene`` at ``unit.frame``.
        unit: the unit.
    """
    from torchrt.rendering import render_samples

    return render_samples(
        _scene_for(scene, unit), unit.start, unit.stop, spp=unit.spp, frame=unit.frame, **unit.options
    )


def render_frame(scene: Scene | None, unit: RenderUnit) -> RenderOutput:
    """Render a whole frame (``torchrt.render(scene, spp, frame=unit.frame, **unit.options)``).

    Args:
        scene: the loaded scene, or None to load ``unit.scene`` at ``unit.frame`` (the usual case:
            each frame is a different scene, and a path is cheap to ship).
        unit: the unit; it must cover all samples (``start == 0``, ``stop == spp``).
    """
    from torchrt.rendering import render

    if (unit.start, unit.stop) != (0, unit.spp):
        raise ValueError(f"a frame unit covers samples [0, {unit.spp}), got [{unit.start}, {unit.stop})")
    return render(_scene_for(scene, unit), spp=unit.spp, frame=unit.frame, **unit.options)
