"""The integrator protocol and the registry that ``render(integrator=...)`` looks names up in.

An integrator turns camera rays into per-lane channels of the contract (:mod:`torchrt.channels`).
It declares the options it takes (name to default), prepares what a render needs once (light
sets, material tables, parsed options: :meth:`Integrator.prepare`), and shades batches of lanes
(:meth:`Integrator.shade`). A new integrator is one module that defines such a class and calls
:func:`register` on an instance; ``torchrt.integrators`` imports the built-in ones.

Example:
    >>> from torchrt.integrators import integrator_names
    >>> integrator_names()
    ('path', 'direct', 'eyelight', 'ao')
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import torch

__all__ = ["Integrator", "ShadingContext", "get_integrator", "integrator_names", "register"]


@dataclass(frozen=True)
class ShadingContext:
    """Everything a shading call needs besides its lanes.

    Attributes:
        scene: the :class:`~torchrt.scene.Scene`.
        sampler: the render's :class:`~torchrt.sampling.samplers.Sampler` (a pure function of
            pixel, sample index and dimension).
        forward: (3,) the camera's forward axis, for view-space depth.
        state: what the integrator's :meth:`Integrator.prepare` returned.
    """

    scene: Any
    sampler: Any
    forward: torch.Tensor
    state: Any


class Integrator(Protocol):
    """What ``render`` needs of an integrator.

    Attributes:
        name: the name ``render(integrator=...)`` and ``--integrator`` use.
        options: the integrator options it accepts, name to default (``None``: the scene's or
            the integrator's own default, see its docs).
        splits_indirect: whether :meth:`shade` can also return ``indirect`` (the light that
            arrived after at least one bounce), which ``clamp_indirect_only`` needs.
    """

    name: str
    options: Mapping[str, object]
    splits_indirect: bool

    def prepare(self, scene: Any, options: Mapping[str, object], spp: int, track_indirect: bool) -> Any:
        """Check ``options`` and build what shading needs (called once per render).

        Raises:
            ValueError: an option value it does not accept (the message names the option).
        """
        ...

    def shade(
        self, ctx: ShadingContext, origins: torch.Tensor, directions: torch.Tensor, pixel: torch.Tensor,
        index: torch.Tensor,
    ) -> dict[str, torch.Tensor]:  # fmt: skip
        """Per-lane (N,C) channels of the camera rays ``(origins, directions)`` of lanes ``(pixel, index)``."""
        ...


_REGISTRY: dict[str, Integrator] = {}


def register(integrator: Integrator) -> Integrator:
    """Make ``integrator`` available to ``render`` under ``integrator.name`` (the last registration wins)."""
    _REGISTRY[integrator.name] = integrator
    return integrator


def integrator_names() -> tuple[str, ...]:
    """The registered integrators, in registration order."""
    return tuple(_REGISTRY)


def get_integrator(name: str) -> Integrator:
    """The integrator registered as ``name``.

    Raises:
        ValueError: no integrator has that name (the message lists the registered ones).
    """
    if name not in _REGISTRY:
        raise ValueError(f"unknown integrator {name!r}; available: {', '.join(_REGISTRY)}")
    return _REGISTRY[name]
