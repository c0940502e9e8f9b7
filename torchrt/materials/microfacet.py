"""Microfacet distributions (GGX / Trowbridge-Reitz and Beckmann), Smith masking, visible-normal sampling.

All directions are in the local shading frame (+z is the normal) as (N,3) tensors. ``alpha`` is
the roughness (N,) or a float (isotropic).

References:
    B. Walter et al., "Microfacet Models for Refraction through Rough Surfaces", EGSR 2007.
    E. Heitz, "Understanding the Masking-Shadowing Function in Microfacet-Based BRDFs", JCGT 3(2), 2014.
    E. Heitz, "Sampling the GGX Distribution of Visible Normals", JCGT 7(4), 2018.
    pbrt-v4 ``TrowbridgeReitzDistribution`` (``src/pbrt/util/scattering.h``).
"""

from __future__ import annotations

import math

import torch

__all__ = [
    "DISTRIBUTIONS",
    "beckmann_d",
    "beckmann_g1",
    "beckmann_lambda",
    "beckmann_sample_visible_normal",
    "beckmann_visible_normal_pdf",
    "ggx_d",
    "ggx_g",
    "ggx_g1",
    "ggx_g_separable",
    "ggx_lambda",
    "ggx_sample_visible_normal",
    "ggx_visible_normal_pdf",
    "microfacet_d",
    "microfacet_g1",
    "normal_pdf",
    "sample_normal",
    "sample_visible_normal",
    "visible_normal_pdf",
]


def ggx_d(m: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """Microfacet normal density ``D(m)`` per unit solid angle of ``m`` (projected: integral of ``D cos = 1``)."""
    cos2 = (m[:, 2] ** 2).clamp(min=1e-30)
    sin2 = (1.0 - cos2).clamp(min=0.0)
    a2 = torch.as_tensor(alpha, dtype=m.dtype, device=m.device) ** 2
    tan2 = sin2 / cos2
    d = 1.0 / (math.pi * a2 * cos2 * cos2 * (1.0 + tan2 / a2) ** 2)
    return torch.where(m[:, 2] > 0, d, torch.zeros_like(d))


def ggx_lambda(w: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """Smith's ``Lambda(w) = (-1 + sqrt(1 + alpha^2 tan^2 theta)) / 2``."""
    cos2 = (w[:, 2] ** 2).clamp(min=1e-30)
    tan2 = (1.0 - cos2).clamp(min=0.0) / cos2
    a2 = torch.as_tensor(alpha, dtype=w.dtype, device=w.device) ** 2
    return (-1.0 + torch.sqrt(1.0 + a2 * tan2)) / 2.0


def ggx_g1(w: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """Smith masking ``G1(w) = 1 / (1 + Lambda(w))``."""
    return 1.0 / (1.0 + ggx_lambda(w, alpha))


def ggx_g(wo: torch.Tensor, wi: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """Height-correlated masking-shadowing ``G(wo, wi) = 1 / (1 + Lambda(wo) + Lambda(wi))`` (Heitz 2014)."""
    return 1.0 / (1.0 + ggx_lambda(wo, alpha) + ggx_lambda(wi, alpha))


def ggx_g_separable(wo: torch.Tensor, wi: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """Separable masking-shadowing ``G1(wo) G1(wi)`` (Mitsuba 3's choice)."""
    return ggx_g1(wo, alpha) * ggx_g1(wi, alpha)


def ggx_sample_visible_normal(wo: torch.Tensor, u: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """A microfacet normal distributed as the normals visible from ``wo`` (Heitz 2018), for ``wo.z > 0``.

    Density :func:`ggx_visible_normal_pdf` per unit solid angle of the normal.
    """
    a = torch.as_tensor(alpha, dtype=wo.dtype, device=wo.device).expand(wo.shape[0])
    # Stretch the view direction to the hemisphere configuration.
    vh = torch.nn.functional.normalize(torch.stack([a * wo[:, 0], a * wo[:, 1], wo[:, 2]], 1), dim=1)
    lensq = vh[:, 0] ** 2 + vh[:, 1] ** 2
    inv = torch.rsqrt(lensq.clamp(min=1e-30))
    t1 = torch.where(
        (lensq > 0)[:, None],
        torch.stack([-vh[:, 1] * inv, vh[:, 0] * inv, torch.zeros_like(inv)], 1),
        torch.tensor([1.0, 0.0, 0.0], dtype=wo.dtype, device=wo.device).expand_as(vh),
    )
    t2 = torch.linalg.cross(vh, t1)
    # A point on the projected disk, warped towards the visible half.
    r = torch.sqrt(u[:, 0])
    phi = 2 * math.pi * u[:, 1]
    p1, p2 = r * torch.cos(phi), r * torch.sin(phi)
    s = 0.5 * (1.0 + vh[:, 2])
    p2 = (1.0 - s) * torch.sqrt((1.0 - p1 * p1).clamp(min=0.0)) + s * p2
    nh = p1[:, None] * t1 + p2[:, None] * t2 + torch.sqrt((1.0 - p1 * p1 - p2 * p2).clamp(min=0.0))[:, None] * vh
    # Unstretch.
    return torch.nn.functional.normalize(torch.stack([a * nh[:, 0], a * nh[:, 1], nh[:, 2].clamp(min=1e-7)], 1), dim=1)


def ggx_visible_normal_pdf(wo: torch.Tensor, m: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """Density of visible normals ``D_wo(m) = G1(wo) max(0, wo.m) D(m) / wo.z`` per unit solid angle of ``m``."""
    cos_o = wo[:, 2].clamp(min=1e-30)
    dot = (wo * m).sum(1).clamp(min=0.0)
    return torch.where(wo[:, 2] > 0, ggx_g1(wo, alpha) * dot * ggx_d(m, alpha) / cos_o, torch.zeros_like(dot))


# ---------------------------------------------------------------------------------------- Beckmann
#: Microfacet distributions the rough BSDFs take (``distribution=``): Mitsuba 3's two.
DISTRIBUTIONS = ("beckmann", "ggx")
_SQRT_PI = math.sqrt(math.pi)


def beckmann_d(m: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """Beckmann normal density ``exp(-tan^2 / alpha^2) / (pi alpha^2 cos^4)`` per unit solid angle of ``m``.

    Projected normalisation as GGX's: the integral of ``D(m) cos theta_m`` over the hemisphere is 1
    (Walter et al. 2007, eq. 25).
    """
    cos2 = (m[:, 2] ** 2).clamp(min=1e-30)
    tan2 = (1.0 - cos2).clamp(min=0.0) / cos2
    a2 = torch.as_tensor(alpha, dtype=m.dtype, device=m.device) ** 2
    d = torch.exp(-tan2 / a2) / (math.pi * a2 * cos2 * cos2)
    return torch.where(m[:, 2] > 0, d, torch.zeros_like(d))


def beckmann_lambda(w: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """Smith's ``Lambda(w) = (erf(a) - 1) / 2 + exp(-a^2) / (2 a sqrt(pi))``, ``a = 1 / (alpha tan theta)``.

    The exact form (Walter et al. 2007, eq. 27; Heitz 2014, eq. 73), with ``erf(a) - 1`` as
    ``-erfc(a)`` so that grazing and normal directions keep their precision. Mitsuba 3 uses
    Walter's rational approximation of ``G1`` instead (within 0.4% of this); the exact one makes
    :func:`beckmann_visible_normal_pdf` the density of :func:`beckmann_sample_visible_normal`.
    """
    cos2 = (w[:, 2] ** 2).clamp(min=1e-300)
    tan = ((1.0 - cos2).clamp(min=0.0) / cos2).sqrt()
    at = torch.as_tensor(alpha, dtype=w.dtype, device=w.device) * tan
    a = 1.0 / at.clamp(min=1e-300)
    lam = 0.5 * (torch.exp(-a * a) / (a * _SQRT_PI) - torch.special.erfc(a))
    return torch.where(at > 0, lam, torch.zeros_like(lam))


def beckmann_g1(w: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """Smith masking ``1 / (1 + Lambda(w))`` for Beckmann."""
    return 1.0 / (1.0 + beckmann_lambda(w, alpha))


def _beckmann_slopes_unit(cos_theta: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Visible slopes of the unit-roughness Beckmann distribution seen from elevation ``theta`` (azimuth 0).

    The x slope inverts the visible-slope CDF numerically (Jakob's improved routine, 2014: an
    initial guess in the erf domain, then three Newton steps); the y slope is the Gaussian
    marginal ``erfinv(2 u - 1)``. Float64 throughout (``erfinv`` near +-1 needs it).
    """
    cos_t = cos_theta.to(torch.float64).clamp(-1.0, 1.0)
    sin_t = (1.0 - cos_t * cos_t).clamp(min=0.0).sqrt()
    tan_t = sin_t / cos_t.clamp(min=1e-300)
    cot_t = cos_t / sin_t.clamp(min=1e-300)
    u1 = u[:, 0].to(torch.float64).clamp(1e-6, 1.0 - 1e-6)
    u2 = u[:, 1].to(torch.float64).clamp(1e-6, 1.0 - 1e-6)
    top = torch.erf(cot_t)
    x = top - (top + 1.0) * torch.erf(torch.sqrt(-torch.log(u1)))
    target = u1 * (1.0 + top + tan_t * torch.exp(-cot_t * cot_t) / _SQRT_PI)
    for _ in range(3):
        slope = torch.erfinv(x)
        value = 1.0 + x + tan_t * torch.exp(-slope * slope) / _SQRT_PI - target
        x = x - value / (1.0 - slope * tan_t)
    return torch.erfinv(x.clamp(-1.0 + 1e-15, 1.0 - 1e-15)), torch.erfinv(2.0 * u2 - 1.0)


def beckmann_sample_visible_normal(wo: torch.Tensor, u: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """A Beckmann microfacet normal distributed as the normals visible from ``wo`` (``wo.z > 0``).

    Heitz and d'Eon 2014: stretch ``wo`` to unit roughness, draw visible slopes there
    (:func:`_beckmann_slopes_unit`), rotate them to ``wo``'s azimuth, unstretch, and turn the
    slope into a normal. Density :func:`beckmann_visible_normal_pdf` per unit solid angle of the normal.

    References:
        E. Heitz, E. d'Eon, "Importance Sampling Microfacet-Based BSDFs using the Distribution of
        Visible Normals", EGSR 2014; W. Jakob, "An Improved Visible Normal Sampling Routine for
        the Beckmann Distribution", 2014 (Mitsuba 3 ``MicrofacetDistribution::sample``).
    """
    a = torch.as_tensor(alpha, dtype=torch.float64, device=wo.device).expand(wo.shape[0])
    w = wo.to(torch.float64)
    ws = torch.nn.functional.normalize(torch.stack([a * w[:, 0], a * w[:, 1], w[:, 2]], 1), dim=1)
    sin_t = (ws[:, 0] ** 2 + ws[:, 1] ** 2).sqrt()
    flat = sin_t > 1e-12
    cos_p = torch.where(flat, ws[:, 0] / sin_t.clamp(min=1e-300), torch.ones_like(sin_t))
    sin_p = torch.where(flat, ws[:, 1] / sin_t.clamp(min=1e-300), torch.zeros_like(sin_t))
    sx, sy = _beckmann_slopes_unit(ws[:, 2], u)
    tx, ty = (cos_p * sx - sin_p * sy) * a, (sin_p * sx + cos_p * sy) * a
    m = torch.nn.functional.normalize(torch.stack([-tx, -ty, torch.ones_like(tx)], 1), dim=1)
    return m.to(wo.dtype)


def beckmann_visible_normal_pdf(wo: torch.Tensor, m: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """Density of visible Beckmann normals ``G1(wo) max(0, wo.m) D(m) / wo.z`` per unit solid angle of ``m``."""
    cos_o = wo[:, 2].clamp(min=1e-30)
    dot = (wo * m).sum(1).clamp(min=0.0)
    return torch.where(wo[:, 2] > 0, beckmann_g1(wo, alpha) * dot * beckmann_d(m, alpha) / cos_o, torch.zeros_like(dot))


# ------------------------------------------------------------------------------- by distribution
def _check(distribution: str) -> None:
    if distribution not in DISTRIBUTIONS:
        raise ValueError(f"unknown microfacet distribution {distribution!r}; available: {', '.join(DISTRIBUTIONS)}")


def microfacet_d(m: torch.Tensor, alpha: torch.Tensor | float, distribution: str = "ggx") -> torch.Tensor:
    """``D(m)`` of ``distribution`` (:data:`DISTRIBUTIONS`) per unit solid angle."""
    _check(distribution)
    return ggx_d(m, alpha) if distribution == "ggx" else beckmann_d(m, alpha)


def microfacet_g1(w: torch.Tensor, alpha: torch.Tensor | float, distribution: str = "ggx") -> torch.Tensor:
    """Smith ``G1(w)`` of ``distribution``."""
    _check(distribution)
    return ggx_g1(w, alpha) if distribution == "ggx" else beckmann_g1(w, alpha)


def sample_visible_normal(
    wo: torch.Tensor, u: torch.Tensor, alpha: torch.Tensor | float, distribution: str = "ggx"
) -> torch.Tensor:
    """A visible normal of ``distribution`` seen from ``wo``; density :func:`visible_normal_pdf`."""
    _check(distribution)
    if distribution == "ggx":
        return ggx_sample_visible_normal(wo, u, alpha)
    return beckmann_sample_visible_normal(wo, u, alpha)


def visible_normal_pdf(
    wo: torch.Tensor, m: torch.Tensor, alpha: torch.Tensor | float, distribution: str = "ggx"
) -> torch.Tensor:
    """Density of visible normals of ``distribution`` per unit solid angle of ``m``."""
    _check(distribution)
    if distribution == "ggx":
        return ggx_visible_normal_pdf(wo, m, alpha)
    return beckmann_visible_normal_pdf(wo, m, alpha)


def sample_normal(
    wo: torch.Tensor, u: torch.Tensor, alpha: torch.Tensor | float, distribution: str = "ggx", visible: bool = True
) -> torch.Tensor:
    """A microfacet normal: visible from ``wo`` (``visible``, Mitsuba's default), else drawn by ``D(m) cos theta_m``.

    The second is Mitsuba 3's ``sample_visible = false`` (Walter et al. 2007, eqs. 28-29 and
    35-36): ``tan^2 theta = alpha^2 u / (1 - u)`` for GGX, ``-alpha^2 log(1 - u)`` for Beckmann,
    ``phi = 2 pi u'``; its density is :func:`normal_pdf` with ``visible=False``.
    """
    if visible:
        return sample_visible_normal(wo, u, alpha, distribution)
    _check(distribution)
    a2 = torch.as_tensor(alpha, dtype=torch.float64, device=wo.device) ** 2
    u0 = u[:, 0].to(torch.float64).clamp(max=1.0 - 1e-12)
    tan2 = a2 * u0 / (1.0 - u0) if distribution == "ggx" else -a2 * torch.log1p(-u0)
    cos = torch.rsqrt(1.0 + tan2)
    sin = (1.0 - cos * cos).clamp(min=0.0).sqrt()
    phi = 2.0 * math.pi * u[:, 1].to(torch.float64)
    m = torch.stack([sin * torch.cos(phi), sin * torch.sin(phi), cos], 1)
    return m.to(wo.dtype)


def normal_pdf(
    wo: torch.Tensor, m: torch.Tensor, alpha: torch.Tensor | float, distribution: str = "ggx", visible: bool = True
) -> torch.Tensor:
    """Density of :func:`sample_normal` per unit solid angle of ``m``: ``D_wo(m)``, or ``D(m) cos theta_m``."""
    if visible:
        return visible_normal_pdf(wo, m, alpha, distribution)
    return microfacet_d(m, alpha, distribution) * m[:, 2].clamp(min=0.0)
