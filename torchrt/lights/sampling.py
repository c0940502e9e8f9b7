"""Light sampling from a shading point: sphere (area or subtended cone), triangle (area), point light.

Every routine returns a :class:`LightSample` with the unit direction to the light, the
distance, the sampled point and its normal, the pdf **per unit solid angle at the shading
point**, and a ``valid`` mask (pdf 0 where invalid). For a sphere, points on its far side are
invisible from outside (the sphere is convex), so area sampling marks them invalid and its
pdf counts only the near intersection. Area sampling's direction density has an integrable
1/cos singularity at the silhouette; the cone has none (lesson L3).

References:
    pbrt-v4 ``Sphere::Sample(ctx, u)`` and ``Triangle::Sample`` (``src/pbrt/shapes.h``);
    M. Pharr, "Adopting lessons from offline ray tracing..." (lesson L3: sample the cone).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from torchrt.geometry.frame import local_to_world
from torchrt.geometry.spheres import intersect_spheres
from torchrt.sampling.warps import square_to_uniform_cone, square_to_uniform_sphere, square_to_uniform_triangle

__all__ = [
    "LightSample",
    "point_light_sample",
    "sphere_area_pdf",
    "sphere_area_sample",
    "sphere_cone_pdf",
    "sphere_cone_pdf_of_hit",
    "sphere_cone_sample",
    "triangle_area_pdf",
    "triangle_area_sample",
]


@dataclass(frozen=True)
class LightSample:
    """A direction towards a light (all fields (N,...) lanes)."""

    wi: torch.Tensor
    dist: torch.Tensor
    point: torch.Tensor
    normal: torch.Tensor
    pdf: torch.Tensor
    valid: torch.Tensor
    is_delta: bool = False


def _to_solid_angle(p: torch.Tensor, x: torch.Tensor, n: torch.Tensor, pdf_area: torch.Tensor):
    d = x - p
    dist2 = (d * d).sum(1)
    dist = torch.sqrt(dist2)
    wi = d / dist.clamp(min=1e-30)[:, None]
    cos_l = (n * -wi).sum(1)
    pdf = pdf_area * dist2 / cos_l.abs().clamp(min=1e-30)
    return wi, dist, cos_l, pdf


def sphere_area_sample(p: torch.Tensor, center: torch.Tensor, radius: torch.Tensor, u: torch.Tensor) -> LightSample:
    """A uniform point on the sphere's surface (density ``1 / (4 pi r^2)`` per unit area), as a direction.

    Points facing away from ``p`` are invalid (hidden by the sphere itself).
    """
    n = square_to_uniform_sphere(u)
    x = center + radius[:, None] * n
    wi, dist, cos_l, pdf = _to_solid_angle(p, x, n, 1.0 / (4 * math.pi * radius**2))
    inside = ((p - center) ** 2).sum(1) < radius**2  # from inside, every point is visible
    valid = (cos_l > 0) | (inside & (cos_l < 0))
    return LightSample(wi, dist, x, n, torch.where(valid, pdf, torch.zeros_like(pdf)), valid)


def sphere_area_pdf(p: torch.Tensor, center: torch.Tensor, radius: torch.Tensor, wi: torch.Tensor) -> torch.Tensor:
    """Solid-angle density of :func:`sphere_area_sample` along ``wi`` (the near intersection only)."""
    inf = torch.full_like(radius, math.inf)
    hit, t = intersect_spheres(p, wi, center, radius, torch.zeros_like(radius), inf)
    x = p + t.nan_to_num(posinf=0.0)[:, None] * wi
    n = (x - center) / radius[:, None]
    _, _, cos_l, pdf = _to_solid_angle(p, x, n, 1.0 / (4 * math.pi * radius**2))
    inside = ((p - center) ** 2).sum(1) < radius**2
    return torch.where(hit & ((cos_l > 0) | inside), pdf, torch.zeros_like(pdf))


def _cos_max(p: torch.Tensor, center: torch.Tensor, radius: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    d2 = ((center - p) ** 2).sum(1)
    sin2 = (radius**2 / d2.clamp(min=1e-30)).clamp(max=1.0)
    # 1 - cos computed without cancellation for small cones.
    one_minus_cos = sin2 / (1.0 + torch.sqrt((1.0 - sin2).clamp(min=0.0)))
    return 1.0 - one_minus_cos, one_minus_cos


def sphere_cone_sample(p: torch.Tensor, center: torch.Tensor, radius: torch.Tensor, u: torch.Tensor) -> LightSample:
    """A uniform direction in the cone the sphere subtends from ``p`` (density ``1 / (2 pi (1 - cos_max))``).

    Shading points inside the sphere fall back to area sampling.
    """
    cos_max, one_minus = _cos_max(p, center, radius)
    axis = torch.nn.functional.normalize(center - p, dim=1)
    local = square_to_uniform_cone(u, cos_max)
    wi = local_to_world(local, axis)
    inf = torch.full_like(radius, math.inf)
    hit, t = intersect_spheres(p, wi, center, radius, torch.zeros_like(radius), inf)
    # Directions at the cone's rim may graze past the sphere by rounding: take the tangent point.
    t_tangent = torch.sqrt(((center - p) ** 2).sum(1) - radius**2).clamp(min=0.0)
    t = torch.where(hit, t, t_tangent)
    x = p + t[:, None] * wi
    n = torch.nn.functional.normalize(x - center, dim=1)
    pdf = 1.0 / (2 * math.pi * one_minus.clamp(min=1e-30))
    inside = ((center - p) ** 2).sum(1) <= radius**2
    area = sphere_area_sample(p, center, radius, u)
    pick = inside[:, None]
    return LightSample(
        torch.where(pick, area.wi, wi), torch.where(inside, area.dist, t), torch.where(pick, area.point, x),
        torch.where(pick, area.normal, n), torch.where(inside, area.pdf, pdf), torch.where(inside, area.valid, True),
    )  # fmt: skip


def sphere_cone_pdf(p: torch.Tensor, center: torch.Tensor, radius: torch.Tensor, wi: torch.Tensor) -> torch.Tensor:
    """Solid-angle density of :func:`sphere_cone_sample` along ``wi`` (0 outside the cone)."""
    cos_max, one_minus = _cos_max(p, center, radius)
    axis = torch.nn.functional.normalize(center - p, dim=1)
    inside_cone = (wi * axis).sum(1) >= cos_max
    pdf = 1.0 / (2 * math.pi * one_minus.clamp(min=1e-30))
    return torch.where(inside_cone, pdf, torch.zeros_like(pdf))


def sphere_cone_pdf_of_hit(
    p: torch.Tensor, center: torch.Tensor, radius: torch.Tensor, dist2: torch.Tensor, cos_l: torch.Tensor
) -> torch.Tensor:
    """Solid-angle density of :func:`sphere_cone_sample` along a direction from ``p`` known to hit the sphere.

    For the MIS weight of a BSDF-sampled ray that hit the light: the cone's density without
    :func:`sphere_cone_pdf`'s test whether the direction lies in the cone, which rounding fails at
    the silhouette for rays that did hit (a zero pdf there gives the hit the full MIS weight, a
    firefly); from inside the sphere, the area-sampling density ``dist2 / (cos_l 4 pi r^2)`` that
    :func:`sphere_cone_sample` falls back to there. As pbrt-v4's ``Sphere::PDF``.

    Args:
        p: (N,3) the shading points.
        center: (N,3) sphere centres.
        radius: (N,) radii.
        dist2: (N,) squared distances from ``p`` to the hit points.
        cos_l: (N,) ``|cos|`` between the ray and the sphere's normal at the hit.
    """
    _, one_minus = _cos_max(p, center, radius)
    cone = 1.0 / (2 * math.pi * one_minus.clamp(min=1e-30))
    inside = ((center - p) ** 2).sum(1) <= radius * radius
    area = dist2 / (cos_l.clamp(min=1e-30) * 4 * math.pi * (radius * radius))
    return torch.where(inside, area, cone)


def triangle_area_sample(
    p: torch.Tensor, v0: torch.Tensor, v1: torch.Tensor, v2: torch.Tensor, u: torch.Tensor
) -> LightSample:
    """A uniform point on the triangle (density ``1 / area``), as a direction; two-sided emitter."""
    b = square_to_uniform_triangle(u)
    x = (1 - b[:, :1] - b[:, 1:]) * v0 + b[:, :1] * v1 + b[:, 1:] * v2
    cross = torch.linalg.cross(v1 - v0, v2 - v0)
    area = 0.5 * cross.norm(dim=1)
    n = cross / (2 * area).clamp(min=1e-30)[:, None]
    wi, dist, cos_l, pdf = _to_solid_angle(p, x, n, 1.0 / area.clamp(min=1e-30))
    valid = (area > 0) & (cos_l.abs() > 0)
    return LightSample(wi, dist, x, n, torch.where(valid, pdf, torch.zeros_like(pdf)), valid)


def triangle_area_pdf(
    p: torch.Tensor, v0: torch.Tensor, v1: torch.Tensor, v2: torch.Tensor, wi: torch.Tensor
) -> torch.Tensor:
    """Solid-angle density of :func:`triangle_area_sample` along ``wi`` (0 where the ray misses the triangle)."""
    from torchrt.geometry.triangles import intersect_triangles, ray_shear

    n_lanes = p.shape[0]
    zero, inf = torch.zeros(n_lanes, dtype=p.dtype), torch.full((n_lanes,), math.inf, dtype=p.dtype)
    hit, t, _, _ = intersect_triangles(p, ray_shear(wi), v0, v1, v2, zero, inf)
    x = p + t.nan_to_num(posinf=0.0)[:, None] * wi
    cross = torch.linalg.cross(v1 - v0, v2 - v0)
    area = 0.5 * cross.norm(dim=1)
    n = cross / (2 * area).clamp(min=1e-30)[:, None]
    _, _, _, pdf = _to_solid_angle(p, x, n, 1.0 / area.clamp(min=1e-30))
    return torch.where(hit, pdf, torch.zeros_like(pdf))


def point_light_sample(p: torch.Tensor, position: torch.Tensor) -> LightSample:
    """The direction to a point light: a delta distribution (pdf 1 by convention, ``is_delta``)."""
    d = position - p
    dist = d.norm(dim=1)
    wi = d / dist.clamp(min=1e-30)[:, None]
    valid = dist > 0
    return LightSample(wi, dist, position.expand_as(p), -wi, valid.to(p.dtype), valid, is_delta=True)
