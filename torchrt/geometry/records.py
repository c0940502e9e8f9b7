"""Records of parallel tensors: the structure-of-arrays work items of the wavefront tracer.

A record is a frozen dataclass whose fields are tensors with the same leading lane
dimension ``N`` (pbrt-v4's ``RayWorkItem`` in torch form). ``take(idx)`` gathers lanes and
``where(mask)`` keeps the lanes of a boolean mask.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Self

import torch

__all__ = ["Hits", "Rays"]


class _Lanes:
    """Mixin: gather or filter every tensor field by lane."""

    def take(self, idx: torch.Tensor) -> Self:
        """Return the record restricted to lanes ``idx`` (int64 indices)."""
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]
        return type(self)(**{k: v[idx] if isinstance(v, torch.Tensor) else v for k, v in fields.items()})

    def where(self, mask: torch.Tensor) -> Self:
        """Return the record restricted to the lanes where ``mask`` is true."""
        return self.take(mask.nonzero().flatten())

    def __len__(self) -> int:
        first = dataclasses.fields(self)[0]  # type: ignore[arg-type]
        return int(getattr(self, first.name).shape[0])


@dataclass(frozen=True)
class Rays(_Lanes):
    """A batch of rays ``o + t d`` for ``t`` in ``(t_min, t_max)``.

    Attributes:
        origin: (N,3) float ray origins.
        direction: (N,3) float directions; need not be unit length (``t`` is in units of it).
        t_min: (N,) lower end of the open interval, usually 0 for offset origins.
        t_max: (N,) upper end; ``inf`` for an unbounded ray.
        pixel_index: (N,) int64 film lane of each ray (``-1`` when none).
    """

    origin: torch.Tensor
    direction: torch.Tensor
    t_min: torch.Tensor
    t_max: torch.Tensor
    pixel_index: torch.Tensor

    @staticmethod
    def make(
        origin: torch.Tensor,
        direction: torch.Tensor,
        *,
        t_min: torch.Tensor | float = 0.0,
        t_max: torch.Tensor | float | None = None,
        pixel_index: torch.Tensor | None = None,
    ) -> Rays:
        """Build a batch, broadcasting scalar ``t_min``/``t_max`` and defaulting pixel indices to ``-1``."""
        n = origin.shape[0]
        kw = {"device": origin.device, "dtype": origin.dtype}
        t_max_t = torch.full((n,), float("inf"), **kw) if t_max is None else torch.as_tensor(t_max, **kw).expand(n)
        t_min_t = torch.as_tensor(t_min, **kw).expand(n)
        if pixel_index is None:
            pixel_index = torch.full((n,), -1, dtype=torch.int64, device=origin.device)
        return Rays(origin, direction, t_min_t.contiguous(), t_max_t.contiguous(), pixel_index)


@dataclass(frozen=True)
class Hits(_Lanes):
    """Closest hits of a ray batch.

    Attributes:
        t: (N,) ray parameter of the hit, ``inf`` for a miss.
        prim_id: (N,) int64 primitive index in the scene's unified numbering
            (triangles first, then spheres), ``-1`` for a miss.
        uv: (N,2) barycentrics ``(b1, b2)`` of a triangle hit (``p = b0 p0 + b1 p1 + b2 p2``),
            or the sphere's ``(phi / 2pi, theta / pi)`` parameterisation of a sphere hit; 0 on a miss.
    """

    t: torch.Tensor
    prim_id: torch.Tensor
    uv: torch.Tensor

    @property
    def valid(self) -> torch.Tensor:
        """(N,) bool: the ray hit something."""
        return self.prim_id >= 0
