"""Rendering: the render loop, its settings, the per-lane shader, and sample blocks.

- :mod:`torchrt.rendering.settings`: :class:`RenderSettings`, every argument that decides the samples;
- :mod:`torchrt.rendering.shading`: :class:`Shader`, lanes to channels (camera, integrator, clamping);
- :mod:`torchrt.rendering.render`: :func:`render` (uniform, adaptive, checkpointed);
- :mod:`torchrt.rendering.blocks`: :func:`render_samples` / :func:`merge_samples`, sample blocks.

``torchrt.render`` is the function :func:`render`; this package is where it lives.
"""

from torchrt.film.accumulator import PassInfo
from torchrt.rendering.blocks import SampleBlock, block_shader, merge_samples, render_samples
from torchrt.rendering.render import RenderInterrupted, render, render_settings, with_motion
from torchrt.rendering.settings import OUTLIER_METHODS, SAMPLERS, RenderSettings
from torchrt.rendering.shading import Shader

__all__ = [
    "OUTLIER_METHODS", "SAMPLERS", "PassInfo", "RenderInterrupted", "RenderSettings", "SampleBlock", "Shader",
    "block_shader", "merge_samples", "render", "render_samples", "render_settings", "with_motion",
]  # fmt: skip
