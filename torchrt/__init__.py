"""torchrt: a path tracer in PyTorch tensor code for studying Monte Carlo sampling and denoising.

The ray-casting core is :class:`Scene` (``trace``/``occluded``); cameras live in
:mod:`torchrt.camera`, renders come from :func:`render` (in :mod:`torchrt.rendering`), images
leave through :mod:`torchrt.io`, and the channels of a render are defined in
:mod:`torchrt.channels`. Every subpackage is reachable as an attribute after ``import torchrt``
(``torchrt.io.write_exr``, ``torchrt.execution.render_passes``, ``torchrt.testing.ztest``); the
heavier ones are imported on first use. docs/architecture.md draws the layers.
"""

from __future__ import annotations

import importlib
from typing import Any

from torchrt.channels import RenderOutput
from torchrt.geometry.records import Hits, Rays
from torchrt.rendering import RenderSettings, merge_samples, render, render_samples
from torchrt.scene import Scene, SceneError, SurfaceInteraction, load_scene

__all__ = [
    "FrameSequence", "Hits", "Rays", "RenderOutput", "RenderSettings", "Scene", "SceneError", "SurfaceInteraction",
    "load_scene", "merge_samples", "render", "render_samples", "render_sequence",
]  # fmt: skip
__version__ = "0.1.0"

#: Subpackages and modules that ``torchrt.<name>`` imports on first access (PEP 562).
SUBMODULES = (
    "camera", "channels", "checks", "cli", "execution", "film", "geometry", "integrators", "io", "keys", "lights",
    "materials", "rendering", "sampling", "scene", "study", "testing",
)  # fmt: skip


#: Public names of modules that ``import torchrt`` need not load: name -> module.
_LAZY_NAMES = {"FrameSequence": "torchrt.execution.sequence", "render_sequence": "torchrt.execution.sequence"}


def __getattr__(name: str) -> Any:
    if name in SUBMODULES:
        return importlib.import_module(f"torchrt.{name}")
    if name in _LAZY_NAMES:
        return getattr(importlib.import_module(_LAZY_NAMES[name]), name)
    raise AttributeError(f"module 'torchrt' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *SUBMODULES])
