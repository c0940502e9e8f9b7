"""Spawning rays from surfaces without self-intersection and without a scene-scale epsilon.

The origin is pushed off the surface along the geometric normal by a fixed number of
units in the last place of each coordinate, so the offset scales with the magnitude of the
coordinates (and therefore with the floating-point error of the hit point) instead of with a
hand-tuned world-space epsilon. Near the origin, where ULPs vanish, a tiny absolute offset
takes over.

References:
    C. Waechter, N. Binder, "A Fast and Robust Method for Avoiding Self-Intersection",
    Ray Tracing Gems, ch. 6, 2019.
"""

from __future__ import annotations

import torch

__all__ = ["offset_ray_origin", "spawn_rays", "spawn_rays_to"]

_ORIGIN = 1.0 / 32.0
_FLOAT_SCALE = 1.0 / 65536.0
_INT_SCALE = 256.0


def offset_ray_origin(p: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
    """Move points ``p`` off their surface along the (unit) geometric normal ``n``.

    Args:
        p: (N,3) float32 or float64 surface points.
        n: (N,3) unit normals on the side the new ray leaves towards.

    Returns:
        (N,3) offset points, same dtype.

    Example:
        >>> q = offset_ray_origin(torch.tensor([[1.0, 0.0, 0.0]]), torch.tensor([[1.0, 0.0, 0.0]]))
        >>> bool(q[0, 0] > 1.0)
        True
    """
    int_dtype = torch.int32 if p.dtype == torch.float32 else torch.int64
    of_i = (_INT_SCALE * n).to(int_dtype)
    bits = p.contiguous().view(int_dtype)
    shifted = torch.where(p < 0, bits - of_i, bits + of_i).view(p.dtype)
    return torch.where(p.abs() < _ORIGIN, p + _FLOAT_SCALE * n, shifted)


def _face_forward(n: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """Flip ``n`` to the hemisphere of ``w``."""
    return torch.where(((n * w).sum(1, keepdim=True)) < 0, -n, n)


def spawn_rays(p: torch.Tensor, n: torch.Tensor, direction: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Origins and directions of rays leaving surface points ``p`` (normal ``n``) along ``direction``.

    Returns:
        ``(origin, direction)``, each (N,3); trace them with ``t_min = 0``.
    """
    return offset_ray_origin(p, _face_forward(n, direction)), direction


def spawn_rays_to(
    p: torch.Tensor, n: torch.Tensor, target: torch.Tensor, n_target: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Shadow rays from ``p`` to ``target``, offset at both ends.

    The direction is ``target' - origin`` (not normalised), so the segment is ``t`` in
    ``(0, 1)``; use ``t_max = 1`` (pbrt's ``ShadowEpsilon`` shortening is applied as ``1 - 1e-4``
    only where no target normal is given).

    Returns:
        ``(origin, direction, t_max)``: (N,3), (N,3) and (N,).
    """
    d0 = target - p
    origin = offset_ray_origin(p, _face_forward(n, d0))
    if n_target is None:
        end = target
        t_max = torch.full((p.shape[0],), 1.0 - 1e-4, dtype=p.dtype, device=p.device)
    else:
        end = offset_ray_origin(target, _face_forward(n_target, -d0))
        t_max = torch.ones(p.shape[0], dtype=p.dtype, device=p.device)
    return origin, end - origin, t_max
