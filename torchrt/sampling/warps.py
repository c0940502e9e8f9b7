"""Sample warps from the unit square, each with its pdf and, where one exists, its inverse.

Names follow Mitsuba 3's triad ``square_to_X``, ``square_to_X_pdf``, ``X_to_square`` so a test
can find all three by name. The full warp set arrives with the sampling issue; the camera's
thin lens needs the concentric disk now.
"""

from __future__ import annotations

import math

import torch

__all__ = [
    "cosine_hemisphere_to_square",
    "square_to_cosine_hemisphere",
    "square_to_cosine_hemisphere_pdf",
    "square_to_uniform_cone",
    "square_to_uniform_cone_pdf",
    "square_to_uniform_disk_concentric",
    "square_to_uniform_disk_concentric_pdf",
    "square_to_uniform_hemisphere",
    "square_to_uniform_hemisphere_pdf",
    "square_to_uniform_sphere",
    "square_to_uniform_sphere_pdf",
    "square_to_uniform_triangle",
    "square_to_uniform_triangle_pdf",
    "uniform_cone_to_square",
    "uniform_disk_concentric_to_square",
    "uniform_hemisphere_to_square",
    "uniform_sphere_to_square",
    "uniform_triangle_to_square",
]


def square_to_uniform_disk_concentric(u: torch.Tensor) -> torch.Tensor:
    """Map the unit square to the unit disk, uniformly by area, with low distortion.

    Args:
        u: (N,2) points in ``[0,1)^2``.

    Returns:
        (N,2) points in the unit disk; density ``1/pi`` per unit area.

    Example:
        >>> square_to_uniform_disk_concentric(torch.tensor([[0.5, 0.5], [1.0, 0.5]]))
        tensor([[0., 0.],
                [1., 0.]])

    References:
        P. Shirley, K. Chiu, "A Low Distortion Map Between Disk and Square", JGT 2(3), 1997.
        pbrt-v4 ``SampleUniformDiskConcentric`` (``src/pbrt/util/sampling.h``).
    """
    a = 2.0 * u - 1.0
    ax, ay = a.unbind(-1)
    use_x = ax.abs() > ay.abs()
    r = torch.where(use_x, ax, ay)
    safe_x = torch.where(ax == 0, torch.ones_like(ax), ax)
    safe_y = torch.where(ay == 0, torch.ones_like(ay), ay)
    theta = torch.where(use_x, (math.pi / 4) * (ay / safe_x), (math.pi / 2) - (math.pi / 4) * (ax / safe_y))
    zero = (ax == 0) & (ay == 0)
    out = torch.stack([r * torch.cos(theta), r * torch.sin(theta)], -1)
    return torch.where(zero[:, None], torch.zeros_like(out), out)


def square_to_uniform_disk_concentric_pdf(p: torch.Tensor, check_domain: bool = False) -> torch.Tensor:
    """Density of :func:`square_to_uniform_disk_concentric` per unit area: ``1/pi`` inside the disk."""
    pdf = torch.full(p.shape[:-1], 1.0 / math.pi, dtype=p.dtype, device=p.device)
    if check_domain:
        pdf = torch.where((p * p).sum(-1) <= 1.0, pdf, torch.zeros_like(pdf))
    return pdf


def uniform_disk_concentric_to_square(p: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`square_to_uniform_disk_concentric` (pbrt-v4 ``InvertUniformDiskConcentricSample``)."""
    x, y = p.unbind(-1)
    r = torch.sqrt(x * x + y * y)
    theta = torch.atan2(y, x)
    theta = torch.where(theta < -math.pi / 4, theta + 2 * math.pi, theta)
    # Sector of the square: right, top, left, bottom.
    right = theta < math.pi / 4
    top = ~right & (theta < 3 * math.pi / 4)
    left = ~right & ~top & (theta < 5 * math.pi / 4)
    ax = torch.where(
        right,
        r,
        torch.where(
            top,
            r * (math.pi / 2 - theta) * 4 / math.pi,
            torch.where(left, -r, r * (theta - 3 * math.pi / 2) * 4 / math.pi),
        ),
    )
    ay = torch.where(
        right, r * theta * 4 / math.pi, torch.where(top, r, torch.where(left, -r * (theta - math.pi) * 4 / math.pi, -r))
    )
    return torch.stack([(ax + 1) / 2, (ay + 1) / 2], -1)


def square_to_uniform_hemisphere(u: torch.Tensor) -> torch.Tensor:
    """Uniform directions on the hemisphere about +z; density ``1 / (2 pi)`` per unit solid angle.

    Example:
        >>> square_to_uniform_hemisphere(torch.tensor([[1.0, 0.0]]))
        tensor([[0., 0., 1.]])

    References:
        pbrt-v4 ``SampleUniformHemisphere`` (``src/pbrt/util/sampling.h``).
    """
    z = u[:, 0]
    r = torch.sqrt((1.0 - z * z).clamp(min=0.0))
    phi = 2 * math.pi * u[:, 1]
    return torch.stack([r * torch.cos(phi), r * torch.sin(phi), z], -1)


def square_to_uniform_hemisphere_pdf(v: torch.Tensor, check_domain: bool = False) -> torch.Tensor:
    """Density of :func:`square_to_uniform_hemisphere` per unit solid angle: ``1 / (2 pi)`` for ``z >= 0``."""
    pdf = torch.full(v.shape[:-1], 1.0 / (2 * math.pi), dtype=v.dtype, device=v.device)
    return torch.where(v[..., 2] >= 0, pdf, torch.zeros_like(pdf)) if check_domain else pdf


def uniform_hemisphere_to_square(v: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`square_to_uniform_hemisphere`."""
    phi = torch.atan2(v[:, 1], v[:, 0])
    phi = torch.where(phi < 0, phi + 2 * math.pi, phi)
    return torch.stack([v[:, 2], phi / (2 * math.pi)], -1)


def square_to_cosine_hemisphere(u: torch.Tensor) -> torch.Tensor:
    """Cosine-weighted directions about +z (Malley's method: lift the concentric disk).

    Density ``cos(theta) / pi`` per unit solid angle.

    Example:
        >>> square_to_cosine_hemisphere(torch.tensor([[0.5, 0.5]]))
        tensor([[0., 0., 1.]])

    References:
        P. Shirley, K. Chiu, "A Low Distortion Map Between Disk and Square", JGT 1997 (the disk);
        pbrt-v4 ``SampleCosineHemisphere`` (``src/pbrt/util/sampling.h``).
    """
    d = square_to_uniform_disk_concentric(u)
    z = torch.sqrt((1.0 - (d * d).sum(-1)).clamp(min=0.0))
    return torch.cat([d, z[:, None]], -1)


def square_to_cosine_hemisphere_pdf(v: torch.Tensor, check_domain: bool = False) -> torch.Tensor:
    """Density of :func:`square_to_cosine_hemisphere` per unit solid angle: ``max(cos theta, 0) / pi``."""
    pdf = v[..., 2] / math.pi
    return pdf.clamp(min=0.0) if check_domain else pdf


def cosine_hemisphere_to_square(v: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`square_to_cosine_hemisphere` (the disk inverse of the direction's xy)."""
    return uniform_disk_concentric_to_square(v[:, :2])


def square_to_uniform_sphere(u: torch.Tensor) -> torch.Tensor:
    """Uniform directions on the unit sphere; density ``1 / (4 pi)`` per unit solid angle.

    References:
        pbrt-v4 ``SampleUniformSphere`` (``src/pbrt/util/sampling.h``).
    """
    z = 1.0 - 2.0 * u[:, 0]
    r = torch.sqrt((1.0 - z * z).clamp(min=0.0))
    phi = 2 * math.pi * u[:, 1]
    return torch.stack([r * torch.cos(phi), r * torch.sin(phi), z], -1)


def square_to_uniform_sphere_pdf(v: torch.Tensor, check_domain: bool = False) -> torch.Tensor:
    """Density of :func:`square_to_uniform_sphere` per unit solid angle: ``1 / (4 pi)``."""
    return torch.full(v.shape[:-1], 1.0 / (4 * math.pi), dtype=v.dtype, device=v.device)


def uniform_sphere_to_square(v: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`square_to_uniform_sphere`."""
    phi = torch.atan2(v[:, 1], v[:, 0])
    phi = torch.where(phi < 0, phi + 2 * math.pi, phi)
    return torch.stack([(1.0 - v[:, 2]) / 2, phi / (2 * math.pi)], -1)


def square_to_uniform_cone(u: torch.Tensor, cos_cutoff: torch.Tensor | float) -> torch.Tensor:
    """Uniform directions in the cone of half-angle ``acos(cos_cutoff)`` about +z.

    Density ``1 / (2 pi (1 - cos_cutoff))`` per unit solid angle. With ``cos_cutoff`` the cosine
    of the half-angle a sphere subtends from a point (``sqrt(1 - (r/d)^2)``) this samples the
    sphere light's cone (lesson L3).

    References:
        pbrt-v4 ``SampleUniformCone`` (``src/pbrt/util/sampling.h``).
    """
    cos_t = (1.0 - u[:, 0]) + u[:, 0] * cos_cutoff
    sin_t = torch.sqrt((1.0 - cos_t * cos_t).clamp(min=0.0))
    phi = 2 * math.pi * u[:, 1]
    return torch.stack([sin_t * torch.cos(phi), sin_t * torch.sin(phi), cos_t], -1)


def square_to_uniform_cone_pdf(
    v: torch.Tensor, cos_cutoff: torch.Tensor | float, check_domain: bool = False
) -> torch.Tensor:
    """Density of :func:`square_to_uniform_cone` per unit solid angle (0 outside the cone when ``check_domain``)."""
    c = torch.as_tensor(cos_cutoff, dtype=v.dtype, device=v.device)
    pdf = (1.0 / (2 * math.pi * (1.0 - c).clamp(min=1e-30))).expand(v.shape[:-1])
    return torch.where(v[..., 2] >= c, pdf, torch.zeros_like(pdf)) if check_domain else pdf


def uniform_cone_to_square(v: torch.Tensor, cos_cutoff: torch.Tensor | float) -> torch.Tensor:
    """Inverse of :func:`square_to_uniform_cone`."""
    c = torch.as_tensor(cos_cutoff, dtype=v.dtype, device=v.device)
    phi = torch.atan2(v[:, 1], v[:, 0])
    phi = torch.where(phi < 0, phi + 2 * math.pi, phi)
    return torch.stack([(1.0 - v[:, 2]) / (1.0 - c), phi / (2 * math.pi)], -1)


def square_to_uniform_triangle(u: torch.Tensor) -> torch.Tensor:
    """Uniform barycentrics ``(b1, b2)`` on a triangle (``b0 = 1 - b1 - b2``); density 2 per unit ``(b1, b2)`` area.

    Heitz's low-distortion map: the square's diagonal halves fold onto the triangle.

    References:
        E. Heitz, "A Low-Distortion Map Between Triangle and Square", Technical report 2019;
        pbrt-v4 ``SampleUniformTriangle``.
    """
    u0, u1 = u[:, 0], u[:, 1]
    lower = u0 < u1
    b0 = torch.where(lower, u0 / 2, u0 - u1 / 2)
    b1 = torch.where(lower, u1 - u0 / 2, u1 / 2)
    return torch.stack([b1, 1.0 - b0 - b1], -1)


def square_to_uniform_triangle_pdf(b: torch.Tensor, check_domain: bool = False) -> torch.Tensor:
    """Density of :func:`square_to_uniform_triangle` per unit ``(b1, b2)`` area: 2 inside the triangle."""
    pdf = torch.full(b.shape[:-1], 2.0, dtype=b.dtype, device=b.device)
    if check_domain:
        inside = (b[..., 0] >= 0) & (b[..., 1] >= 0) & (b[..., 0] + b[..., 1] <= 1)
        pdf = torch.where(inside, pdf, torch.zeros_like(pdf))
    return pdf


def uniform_triangle_to_square(b: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`square_to_uniform_triangle` (pbrt-v4 ``InvertUniformTriangleSample``)."""
    b1 = b[:, 0]
    b0 = 1.0 - b[:, 0] - b[:, 1]
    lower = b0 < b1  # the half of the square with u0 < u1
    u0 = torch.where(lower, 2 * b0, b0 + b1)
    u1 = torch.where(lower, b1 + b0, 2 * b1)
    return torch.stack([u0, u1], -1)
