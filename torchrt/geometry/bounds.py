"""Axis-aligned boxes: the robust slab test and box areas.

References:
    A. Williams et al., "An Efficient and Robust Ray-Box Intersection Algorithm", JGT 2005.
    pbrt-v4, ``Bounds3::IntersectP`` (the ``1 + 2 gamma(3)`` widening of the far distance).
"""

from __future__ import annotations

import torch

__all__ = ["box_area", "safe_reciprocal", "slab_test"]

_GAMMA3 = 3 * 2.0**-24 / (1 - 3 * 2.0**-24)


def safe_reciprocal(direction: torch.Tensor) -> torch.Tensor:
    """``1/d`` clamped to the largest finite value, keeping the sign of a zero component.

    A zero component gives ``+-max`` instead of ``inf``, so ``(lo - o) * inv`` is never
    ``0 * inf = NaN``: a ray parallel to a slab is inside it or outside it, never undefined.

    Example:
        >>> safe_reciprocal(torch.tensor([[2.0, 0.0, -0.0]]))
        tensor([[ 5.0000e-01,  3.4028e+38, -3.4028e+38]])
    """
    big = torch.finfo(direction.dtype).max
    return (1.0 / direction).clamp(-big, big)


def slab_test(
    origin: torch.Tensor,
    inv_dir: torch.Tensor,
    lo: torch.Tensor,
    hi: torch.Tensor,
    t_min: torch.Tensor,
    t_max: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Ray ``i`` against box ``i``: whether the ray's ``[t_min, t_max]`` overlaps the box.

    Args:
        origin: (N,3) ray origins.
        inv_dir: (N,3) :func:`safe_reciprocal` of the directions.
        lo: (N,3) box minima.
        hi: (N,3) box maxima (an empty box has ``lo > hi`` and is never hit).
        t_min: (N,) lower end of the ray interval.
        t_max: (N,) upper end of the ray interval.

    Returns:
        ``(hit, t_near)``: (N,) bool and the entry distance (clamped to ``t_min``).
    """
    t0 = (lo - origin) * inv_dir
    t1 = (hi - origin) * inv_dir
    near = torch.minimum(t0, t1).amax(dim=1)
    far = torch.maximum(t0, t1).amin(dim=1) * (1 + 2 * _GAMMA3)
    near = torch.maximum(near, t_min)
    far = torch.minimum(far, t_max)
    return near <= far, near


def box_area(lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    """Surface area of boxes ``(..., 3)``; 0 for empty boxes."""
    d = (hi - lo).clamp(min=0)
    dx, dy, dz = d.unbind(-1)
    return 2.0 * (dx * dy + dy * dz + dz * dx)
