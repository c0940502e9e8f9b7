"""BSDFs in the local shading frame: Lambertian diffuse and the rough conductor (GGX or Beckmann).

Conventions (Mitsuba 3): directions point away from the surface, +z is the shading normal;
``eval`` returns the BSDF times the foreshortening ``|cos theta_i|``; ``pdf`` is per unit solid
angle of ``wi``; ``sample`` returns a :class:`~torchrt.materials.record.BSDFSample` (``weight =
eval / pdf``, weight 0 and pdf 0 where sampling fails, ``delta`` False: these lobes are not
deltas). Colours are (N,3) or (3,) tensors.

References:
    pbrt-v4 ``DiffuseBxDF`` and ``ConductorBxDF`` (``src/pbrt/bxdfs.h``); Mitsuba 3
    ``src/bsdfs/diffuse.cpp``, ``roughconductor.cpp``.
"""

from __future__ import annotations

import math

import torch

from torchrt.materials.microfacet import microfacet_d, microfacet_g1, normal_pdf, sample_normal
from torchrt.materials.record import BSDFSample
from torchrt.sampling.warps import square_to_cosine_hemisphere, square_to_cosine_hemisphere_pdf

__all__ = [
    "conductor_fresnel",
    "diffuse_eval",
    "diffuse_pdf",
    "diffuse_sample",
    "rough_conductor_eval",
    "rough_conductor_pdf",
    "rough_conductor_sample",
]


def _same_side(wo: torch.Tensor, wi: torch.Tensor) -> torch.Tensor:
    return (wo[:, 2] > 0) & (wi[:, 2] > 0)


def diffuse_eval(reflectance: torch.Tensor, wo: torch.Tensor, wi: torch.Tensor) -> torch.Tensor:
    """``R / pi * cos theta_i`` for ``wo`` and ``wi`` above the surface, else 0. (N,3)."""
    cos = torch.where(_same_side(wo, wi), wi[:, 2], torch.zeros_like(wi[:, 2]))
    return reflectance * (cos / math.pi)[:, None]


def diffuse_pdf(wo: torch.Tensor, wi: torch.Tensor) -> torch.Tensor:
    """Cosine-hemisphere density of ``wi`` (per unit solid angle) when both lie above the surface."""
    return torch.where(_same_side(wo, wi), square_to_cosine_hemisphere_pdf(wi), torch.zeros_like(wi[:, 2]))


def diffuse_sample(reflectance: torch.Tensor, wo: torch.Tensor, u: torch.Tensor) -> BSDFSample:
    """Cosine-weighted ``wi``; weight ``R`` (the cosine and 1/pi cancel against the pdf)."""
    wi = square_to_cosine_hemisphere(u)
    pdf = diffuse_pdf(wo, wi)
    valid = pdf > 0
    weight = torch.where(valid[:, None], reflectance.expand(wo.shape[0], 3), torch.zeros(1, dtype=wo.dtype))
    return BSDFSample(wi, weight, pdf, valid, torch.zeros_like(valid))


def conductor_fresnel(cos_i: torch.Tensor, eta: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
    """Unpolarised Fresnel reflectance of a conductor with complex IOR ``eta + i k`` (per channel). (N,3).

    References:
        pbrt-v4 ``FrComplex`` (``src/pbrt/util/scattering.h``).
    """
    c = cos_i.clamp(0.0, 1.0)[:, None].to(torch.complex128)
    n = torch.complex(eta.double(), k.double()).expand(cos_i.shape[0], -1)
    sin2 = 1 - c * c
    sin2_t = sin2 / (n * n)
    cos_t = torch.sqrt(1 - sin2_t)
    r_parl = (n * c - cos_t) / (n * c + cos_t)
    r_perp = (c - n * cos_t) / (c + n * cos_t)
    return ((r_parl.abs() ** 2 + r_perp.abs() ** 2) / 2).to(cos_i.dtype)


def _fresnel(cos: torch.Tensor, eta: torch.Tensor | None, k: torch.Tensor | None) -> torch.Tensor:
    if eta is None or k is None:  # Mitsuba's material "none": a perfect mirror
        return torch.ones(cos.shape[0], 3, dtype=cos.dtype, device=cos.device)
    return conductor_fresnel(cos, eta, k)


def rough_conductor_eval(
    alpha: float,
    wo: torch.Tensor,
    wi: torch.Tensor,
    eta: torch.Tensor | None = None,
    k: torch.Tensor | None = None,
    distribution: str = "ggx",
) -> torch.Tensor:
    """``F(wo.m) D(m) G(wo, wi) / (4 cos_o cos_i) * cos_i`` with the half vector ``m``. (N,3).

    ``D`` is ``distribution``'s (``"ggx"`` or ``"beckmann"``, Mitsuba 3's default); ``G`` is
    the separable Smith term ``G1(wo) G1(wi)``, as Mitsuba 3's ``roughconductor`` uses it (GGX
    values agree with Mitsuba 3.9.1 to 1e-6 relative, tested); the height-correlated GGX form
    (pbrt-v4) is :func:`torchrt.materials.microfacet.ggx_g`.
    """
    ok = _same_side(wo, wi)
    m = torch.nn.functional.normalize(wo + wi, dim=1)
    cos_o = wo[:, 2].clamp(min=1e-30)
    g = microfacet_g1(wo, alpha, distribution) * microfacet_g1(wi, alpha, distribution)
    value = microfacet_d(m, alpha, distribution) * g / (4.0 * cos_o)
    value = torch.where(ok, value, torch.zeros_like(value))
    return _fresnel((wo * m).sum(1), eta, k) * value[:, None]


def rough_conductor_pdf(
    alpha: float, wo: torch.Tensor, wi: torch.Tensor, distribution: str = "ggx", visible: bool = True
) -> torch.Tensor:
    """Density of ``wi`` per unit solid angle: ``D_wo(m) / (4 |wo . m|)``.

    With ``visible`` False (normals drawn by ``D cos``): ``D(m) cos theta_m / (4 |wo . m|)``.
    """
    ok = _same_side(wo, wi)
    m = torch.nn.functional.normalize(wo + wi, dim=1)
    dot = (wo * m).sum(1).abs().clamp(min=1e-30)
    pdf = normal_pdf(wo, m, alpha, distribution, visible) / (4.0 * dot)
    return torch.where(ok, pdf, torch.zeros_like(pdf))


def rough_conductor_sample(
    alpha: float,
    wo: torch.Tensor,
    u: torch.Tensor,
    eta: torch.Tensor | None = None,
    k: torch.Tensor | None = None,
    distribution: str = "ggx",
    visible: bool = True,
) -> BSDFSample:
    """Reflect ``wo`` about a sampled normal (visible from ``wo``, or by ``D cos`` when not ``visible``).

    ``valid`` is False where the reflection goes below the surface.
    """
    m = sample_normal(wo, u, alpha, distribution, visible)
    wi = 2.0 * (wo * m).sum(1, keepdim=True) * m - wo
    pdf = rough_conductor_pdf(alpha, wo, wi, distribution, visible)
    valid = (pdf > 0) & _same_side(wo, wi)
    f = rough_conductor_eval(alpha, wo, wi, eta, k, distribution)
    weight = torch.where(valid[:, None], f / pdf.clamp(min=1e-30)[:, None], torch.zeros_like(f))
    return BSDFSample(wi, weight, torch.where(valid, pdf, torch.zeros_like(pdf)), valid, torch.zeros_like(valid))
