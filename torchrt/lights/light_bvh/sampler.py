"""The light BVH behind the ``LightSampler`` interface of :mod:`torchrt.lights.selection`.

:class:`BVHLightSampler` wraps a :class:`~torchrt.lights.light_bvh.tree.LightBVH` (Conty Estevez
and Kulla 2018) so that it is chosen and called like the uniform and power samplers; its pmfs
are probabilities (unitless), as there.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from torchrt.lights.light_bvh.bounds import LightBounds
from torchrt.lights.light_bvh.tree import LightBVH

__all__ = ["BVHLightSampler"]


@dataclass(frozen=True)
class BVHLightSampler:
    """Light selection by the light BVH: the ``LightSampler`` interface with the shading point.

    ``sample(u, p, n)`` and ``pmf(light, p, n)`` take the uniforms (or light indices) first, like
    every sampler of :mod:`torchrt.lights.selection`; ``p`` is required, ``n`` may be ``None``
    (no normal). (:class:`LightBVH` itself takes the shading point first: ``sample(p, n, u)``.)
    """

    bvh: LightBVH

    @staticmethod
    def build(bounds: LightBounds, **options: int) -> BVHLightSampler:
        """Build the tree (``options``: ``buckets``, ``max_depth`` of :meth:`LightBVH.build`)."""
        return BVHLightSampler(LightBVH.build(bounds, **options))

    @property
    def count(self) -> int:
        """Number of lights ``K``."""
        return self.bvh.num_lights

    def sample(
        self, u: torch.Tensor, p: torch.Tensor | None = None, n: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(N,) uniforms and (N,3) shading points (and normals) to ``(light index, pmf)`` (:meth:`LightBVH.sample`).

        Raises:
            ValueError: no shading points.
        """
        if p is None:
            raise ValueError("the BVH light sampler needs the shading points p")
        return self.bvh.sample(p, n, u)

    def pmf(self, light: torch.Tensor, p: torch.Tensor | None = None, n: torch.Tensor | None = None) -> torch.Tensor:
        """Probability of choosing each light at each shading point (:meth:`LightBVH.pmf`).

        Raises:
            ValueError: no shading points.
        """
        if p is None:
            raise ValueError("the BVH light sampler needs the shading points p")
        return self.bvh.pmf(p, n, light)
