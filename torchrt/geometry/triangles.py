"""Watertight ray/triangle intersection (Woop, Benthin and Wald 2013).

The ray is moved to the origin and sheared so that it points down +z; each vertex is then
transformed by the same per-ray map, so a vertex shared by two triangles lands on the same
2D point for both of them. The three 2D edge functions are computed in float64: the products
of float32 values are exact there, and each difference is rounded once, so the sign of an edge
function is exact and the two triangles sharing an edge see exactly opposite values. A ray
aimed at a shared edge or vertex therefore hits at least one of the triangles around it.

References:
    S. Woop, C. Benthin, I. Wald, "Watertight Ray/Triangle Intersection", JCGT 2(1), 2013.
    pbrt-v4, ``IntersectTriangle`` in ``src/pbrt/shapes.h`` (the conservative t bound).
"""

from __future__ import annotations

import torch

__all__ = ["intersect_triangles", "ray_shear"]

_EPS32 = 2.0**-24


def _gamma(n: int) -> float:
    """Pbrt's bound ``n eps / (1 - n eps)`` on the relative error of ``n`` float32 operations."""
    return n * _EPS32 / (1.0 - n * _EPS32)


def ray_shear(direction: torch.Tensor) -> torch.Tensor:
    """Per-ray shear map of the watertight test, as three rows ``(Mx, My, Mz)``.

    With ``kz`` the axis of the largest ``|d|`` and ``(kx, ky)`` the next two (cyclic), a point
    ``a`` relative to the ray origin maps to ``x = a[kx] + Sx a[kz]``, ``y = a[ky] + Sy a[kz]``,
    ``z = Sz a[kz]`` with ``Sx = -d[kx]/d[kz]``, ``Sy = -d[ky]/d[kz]``, ``Sz = 1/d[kz]``. Every row has
    one entry 1 (or ``Sz``), one ``S`` and one exact zero, so ``a @ row`` rounds like the scalar form.

    Args:
        direction: (N,3) ray directions, not all zero.

    Returns:
        (N,9) rows ``Mx | My | Mz`` concatenated.

    Example:
        >>> ray_shear(torch.tensor([[0.0, 0.0, 2.0]])).abs().tolist()
        [[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.5]]
    """
    kz = direction.abs().argmax(dim=1)
    kx = (kz + 1) % 3
    ky = (kx + 1) % 3
    dz = direction.gather(1, kz[:, None]).squeeze(1)
    dx = direction.gather(1, kx[:, None]).squeeze(1)
    dy = direction.gather(1, ky[:, None]).squeeze(1)
    sz = 1.0 / dz
    sx = -dx * sz
    sy = -dy * sz
    n = direction.shape[0]
    eye = torch.eye(3, dtype=direction.dtype, device=direction.device)
    ez = eye[kz]
    mx = eye[kx] + sx[:, None] * ez
    my = eye[ky] + sy[:, None] * ez
    mz = sz[:, None] * ez
    return torch.cat([mx, my, mz], dim=1).reshape(n, 9)


def intersect_triangles(
    origin: torch.Tensor,
    shear: torch.Tensor,
    v0: torch.Tensor,
    v1: torch.Tensor,
    v2: torch.Tensor,
    t_min: torch.Tensor,
    t_max: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Intersect ray ``i`` with triangle ``i`` for every lane (a paired, not a cross, test).

    Args:
        origin: (N,3) ray origins.
        shear: (N,9) rows from :func:`ray_shear` of the ray directions.
        v0: (N,3) first vertices.
        v1: (N,3) second vertices.
        v2: (N,3) third vertices.
        t_min: (N,) open lower bound on ``t``.
        t_max: (N,) open upper bound on ``t``.

    Returns:
        ``(hit, t, b1, b2)``: (N,) bool, and the ray parameter and the barycentrics of ``v1`` and
        ``v2`` (``b0 = 1 - b1 - b2``), each (N,) in the ray dtype; ``t`` is ``inf`` where not hit.
        Degenerate (zero-area) triangles and rays in the triangle's plane never hit.
    """
    mx, my, mz = shear[:, 0:3], shear[:, 3:6], shear[:, 6:9]
    a0 = v0 - origin
    a1 = v1 - origin
    a2 = v2 - origin
    # Shear every vertex with the same per-ray map (the source of watertightness).
    x0, y0, z0 = (a0 * mx).sum(1), (a0 * my).sum(1), (a0 * mz).sum(1)
    x1, y1, z1 = (a1 * mx).sum(1), (a1 * my).sum(1), (a1 * mz).sum(1)
    x2, y2, z2 = (a2 * mx).sum(1), (a2 * my).sum(1), (a2 * mz).sum(1)
    # Edge functions in float64: exact products, one rounding per difference.
    X0, Y0, X1, Y1, X2, Y2 = (c.double() for c in (x0, y0, x1, y1, x2, y2))
    e0 = X1 * Y2 - Y1 * X2
    e1 = X2 * Y0 - Y2 * X0
    e2 = X0 * Y1 - Y0 * X1
    mixed = ((e0 < 0) | (e1 < 0) | (e2 < 0)) & ((e0 > 0) | (e1 > 0) | (e2 > 0))
    det = e0 + e1 + e2
    t_scaled = e0 * z0.double() + e1 * z1.double() + e2 * z2.double()
    safe_det = torch.where(det == 0, torch.ones_like(det), det)
    inv_det = 1.0 / safe_det
    t = (t_scaled * inv_det).to(origin.dtype)
    # Conservative bound on the error of t (pbrt-v4), so that hits at t ~ 0 are rejected.
    max_zt = torch.maximum(torch.maximum(z0.abs(), z1.abs()), z2.abs())
    max_xt = torch.maximum(torch.maximum(x0.abs(), x1.abs()), x2.abs())
    max_yt = torch.maximum(torch.maximum(y0.abs(), y1.abs()), y2.abs())
    delta_z = _gamma(3) * max_zt
    delta_x = _gamma(5) * (max_xt + max_zt)
    delta_y = _gamma(5) * (max_yt + max_zt)
    delta_e = 2.0 * (_gamma(2) * max_xt * max_yt + delta_y * max_xt + delta_x * max_yt)
    max_e = torch.maximum(torch.maximum(e0.abs(), e1.abs()), e2.abs()).to(origin.dtype)
    delta_t = 3.0 * (_gamma(3) * max_e * max_zt + delta_e * max_zt + delta_z * max_e) * inv_det.abs().to(origin.dtype)
    hit = (~mixed) & (det != 0) & (t > delta_t) & (t > t_min) & (t < t_max)
    b1 = (e1 * inv_det).to(origin.dtype)
    b2 = (e2 * inv_det).to(origin.dtype)
    inf = torch.full_like(t, float("inf"))
    return hit, torch.where(hit, t, inf), b1, b2
