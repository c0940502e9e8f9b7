"""Robust ray/sphere intersection and the sphere's surface parameterisation.

The discriminant is formed from the vector from the centre to the ray's point of closest
approach instead of ``b^2 - 4ac``, which loses all precision for small or distant spheres,
and the two roots are taken from the numerically stable quadratic formula.

References:
    E. Haines, J. Guenter, T. Akenine-Moller, "Precision Improvements for Ray/Sphere
    Intersection", Ray Tracing Gems, ch. 7, 2019.
    pbrt-v4, ``Sphere::BasicIntersect`` in ``src/pbrt/shapes.h``.
"""

from __future__ import annotations

import math

import torch

__all__ = ["intersect_spheres", "sphere_uv"]


def _sqrt_rounded(x: torch.Tensor) -> torch.Tensor:
    """The correctly rounded square root, on every backend.

    torch's float32 ``sqrt`` on the CPU goes through MKL and is sometimes one ulp off, so the root
    is taken in float64 and rounded once. That is the correctly rounded float32 root: the exact
    root of a float32 lies at least about 2^-49 (relative) from any float32 rounding boundary, far
    more than a float64 root's error. The native kernel's ``sqrtf`` gives the same bits.
    """
    if x.dtype != torch.float32:
        return torch.sqrt(x)
    return torch.sqrt(x.double()).to(x.dtype)


def intersect_spheres(
    origin: torch.Tensor,
    direction: torch.Tensor,
    center: torch.Tensor,
    radius: torch.Tensor,
    t_min: torch.Tensor,
    t_max: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Intersect ray ``i`` with sphere ``i`` (paired lanes); the nearest root in ``(t_min, t_max)``.

    Args:
        origin: (N,3) ray origins.
        direction: (N,3) ray directions (any non-zero length).
        center: (N,3) sphere centres.
        radius: (N,) sphere radii (> 0).
        t_min: (N,) open lower bound.
        t_max: (N,) open upper bound.

    Returns:
        ``(hit, t)``: (N,) bool and (N,) ray parameter, ``inf`` where not hit.

    Example:
        >>> o = torch.tensor([[0.0, 0.0, -5.0]]); d = torch.tensor([[0.0, 0.0, 1.0]])
        >>> intersect_spheres(o, d, torch.zeros(1, 3), torch.ones(1), torch.zeros(1), torch.full((1,), 1e9))
        (tensor([True]), tensor([4.]))
    """
    f = origin - center
    a = (direction * direction).sum(1)
    beta = (f * direction).sum(1)  # half of the quadratic's b
    safe_a = torch.where(a > 0, a, torch.ones_like(a))
    closest = f - (beta / safe_a)[:, None] * direction
    r2 = radius * radius
    disc = safe_a * (r2 - (closest * closest).sum(1))
    c = (f * f).sum(1) - r2
    root = _sqrt_rounded(disc.clamp(min=0))
    q = -(beta + torch.copysign(root, beta))
    safe_q = torch.where(q == 0, torch.ones_like(q), q)
    ta = torch.where(q == 0, torch.zeros_like(q), c / safe_q)
    tb = q / safe_a
    t0 = torch.minimum(ta, tb)
    t1 = torch.maximum(ta, tb)
    ok = (disc >= 0) & (a > 0)
    use0 = ok & (t0 > t_min) & (t0 < t_max)
    use1 = ok & ~use0 & (t1 > t_min) & (t1 < t_max)
    t = torch.where(use0, t0, torch.where(use1, t1, torch.full_like(t0, float("inf"))))
    return use0 | use1, t


def sphere_uv(p_local: torch.Tensor) -> torch.Tensor:
    """Sphere parameterisation ``(phi / 2pi, theta / pi)`` of points relative to the centre.

    ``phi`` is measured in the xy plane from +x in ``[0, 2pi)``; ``theta`` from +z.

    Args:
        p_local: (N,3) points on the sphere minus its centre.

    Returns:
        (N,2) in ``[0, 1]^2``.
    """
    x, y, z = p_local.unbind(-1)
    r = p_local.norm(dim=1).clamp(min=torch.finfo(p_local.dtype).tiny)
    phi = torch.atan2(y, x)
    phi = torch.where(phi < 0, phi + 2 * math.pi, phi)
    theta = torch.acos((z / r).clamp(-1.0, 1.0))
    return torch.stack([phi / (2 * math.pi), theta / math.pi], dim=1)
