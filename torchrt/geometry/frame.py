"""Orthonormal frames about a normal, for turning local-space directions into world space.

References:
    T. Duff et al., "Building an Orthonormal Basis, Revisited", JCGT 6(1), 2017.
"""

from __future__ import annotations

import torch

__all__ = ["local_to_world", "orthonormal_basis"]


def orthonormal_basis(n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Tangents ``(s, t)`` with ``(s, t, n)`` right-handed and orthonormal, for unit normals ``n`` (N,3).

    Example:
        >>> s, t = orthonormal_basis(torch.tensor([[0.0, 0.0, 1.0]]))
        >>> torch.linalg.cross(s, t).tolist()
        [[0.0, 0.0, 1.0]]
    """
    x, y, z = n.unbind(-1)
    sign = torch.where(z >= 0, torch.ones_like(z), -torch.ones_like(z))
    a = -1.0 / (sign + z)
    b = x * y * a
    s = torch.stack([1.0 + sign * x * x * a, sign * b, -sign * x], -1)
    t = torch.stack([b, sign + y * y * a, -y], -1)
    return s, t


def local_to_world(v: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
    """Directions ``v`` (N,3) given in the frame whose +z is ``n`` (N,3), in world space."""
    s, t = orthonormal_basis(n)
    return v[:, :1] * s + v[:, 1:2] * t + v[:, 2:] * n
