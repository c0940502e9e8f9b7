"""Light selection: which light a shading point samples (uniform or proportional to power).

Both share ``sample(u) -> (light, pmf)`` and ``pmf(light)`` (pbrt-v4 ``LightSampler``); the
light BVH of Conty and Kulla 2018, which also uses the shading point, arrives with the path tracer.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from torchrt.sampling.discrete import AliasTable

__all__ = ["LIGHT_SAMPLERS", "PowerLightSampler", "UniformLightSampler", "make_light_sampler"]

LIGHT_SAMPLERS = ("uniform", "power")


@dataclass(frozen=True)
class UniformLightSampler:
    """Every light with probability 1 / count."""

    count: int

    def sample(self, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N,) uniforms to ``(light index, pmf)``."""
        idx = (u.double() * self.count).long().clamp(max=self.count - 1)
        return idx, torch.full(u.shape, 1.0 / self.count, dtype=torch.float64, device=u.device)

    def pmf(self, light: torch.Tensor) -> torch.Tensor:
        """Probability of choosing each light."""
        return torch.full(light.shape, 1.0 / self.count, dtype=torch.float64, device=light.device)


@dataclass(frozen=True)
class PowerLightSampler:
    """Lights in proportion to their emitted power (an alias table)."""

    table: AliasTable

    def sample(self, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N,) uniforms to ``(light index, pmf)``."""
        return self.table.sample(u)

    def pmf(self, light: torch.Tensor) -> torch.Tensor:
        """Probability of choosing each light."""
        return self.table.pmf(light)


def make_light_sampler(name: str, powers: torch.Tensor) -> UniformLightSampler | PowerLightSampler:
    """A light sampler by name over lights with the given (K,) powers.

    Raises:
        ValueError: an unknown name (listing the available ones) or no lights.
    """
    if name not in LIGHT_SAMPLERS:
        raise ValueError(f"unknown light sampler {name!r}; available: {', '.join(LIGHT_SAMPLERS)}")
    if powers.numel() == 0:
        raise ValueError("a light sampler needs at least one light")
    if name == "uniform":
        return UniformLightSampler(int(powers.numel()))
    return PowerLightSampler(AliasTable.build(powers))
