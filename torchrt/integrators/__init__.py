"""Integrators: per-lane shading of camera rays into the channels of :mod:`torchrt.channels`.

Each integrator is one module with a class that follows :class:`~torchrt.integrators.base.Integrator`;
:func:`~torchrt.integrators.base.register` makes it available to ``render(integrator=...)``. The
built-in ones are registered here, in this order: ``path`` and ``direct``
(:mod:`~torchrt.integrators.path`), ``eyelight`` (:mod:`~torchrt.integrators.eyelight`) and ``ao``
(:mod:`~torchrt.integrators.ao`).
"""

from torchrt.integrators.ao import AmbientOcclusion, shade_ao
from torchrt.integrators.base import Integrator, ShadingContext, get_integrator, integrator_names, register
from torchrt.integrators.eyelight import EyeLight, shade_eyelight
from torchrt.integrators.path import PathIntegrator, PathOptions, shade_path

for _builtin in (PathIntegrator("path"), PathIntegrator("direct"), EyeLight(), AmbientOcclusion()):
    register(_builtin)

__all__ = [
    "AmbientOcclusion", "EyeLight", "Integrator", "PathIntegrator", "PathOptions", "ShadingContext",
    "get_integrator", "integrator_names", "register", "shade_ao", "shade_eyelight", "shade_path",
]  # fmt: skip
