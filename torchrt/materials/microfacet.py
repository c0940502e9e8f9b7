"""The GGX (Trowbridge-Reitz) microfacet distribution, its Smith masking, and visible-normal sampling.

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
    "ggx_d",
    "ggx_g",
    "ggx_g1",
    "ggx_g_separable",
    "ggx_lambda",
    "ggx_sample_visible_normal",
    "ggx_visible_normal_pdf",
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
