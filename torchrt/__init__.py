"""torchrt: a path tracer in PyTorch tensor code for studying Monte Carlo sampling and denoising.

The ray-casting core is :class:`Scene` (``trace``/``occluded``); cameras live in
:mod:`torchrt.camera`, renders come from :func:`render`, images leave through :mod:`torchrt.io`.
"""

from torchrt.integrators.output import RenderOutput
from torchrt.records import Hits, Rays
from torchrt.render import render  # the function shadows the module name, as DESIGN.md's contract has it
from torchrt.scene import Scene, SceneError, SurfaceInteraction, load_scene
from torchrt.sequence import FrameSequence, render_sequence

__all__ = [
    "FrameSequence", "Hits", "Rays", "RenderOutput", "Scene", "SceneError", "SurfaceInteraction", "load_scene",
    "render", "render_sequence",
]  # fmt: skip
__version__ = "0.1.0"
