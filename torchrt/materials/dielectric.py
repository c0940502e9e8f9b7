"""Dielectric interfaces: the Fresnel equations, the smooth dielectric and the GGX rough dielectric.

Conventions (Mitsuba 3, as in :mod:`torchrt.materials.bsdfs`): local shading frame with +z the
normal, ``wo`` and ``wi`` point away from the surface, ``wo.z < 0`` means ``wo`` lies inside
(the side ``int_ior``); ``eta = int_ior / ext_ior`` is a python float; ``eval`` returns the
BSDF times ``|cos theta_i|`` (N,3); ``pdf`` is per unit solid angle of ``wi`` (N,); sampling
returns a :class:`~torchrt.materials.record.BSDFSample`. Transmission uses radiance transport:
its value carries Mitsuba's ``1 / eta^2`` solid-angle compression factor (``TransportMode::Radiance``).

References:
    B. Walter et al., "Microfacet Models for Refraction through Rough Surfaces", EGSR 2007.
    E. Heitz, "Sampling the GGX Distribution of Visible Normals", JCGT 7(4), 2018.
    Mitsuba 3 ``include/mitsuba/render/fresnel.h``, ``src/bsdfs/dielectric.cpp``,
    ``src/bsdfs/roughdielectric.cpp``.
"""

from __future__ import annotations

import torch

from torchrt.materials.microfacet import microfacet_d, microfacet_g1, normal_pdf, sample_normal
from torchrt.materials.record import BSDFSample

__all__ = [
    "dielectric_eval",
    "dielectric_pdf",
    "dielectric_sample",
    "fresnel_dielectric",
    "ggx_g1_oriented",
    "reflect",
    "refract",
    "rough_dielectric_eval",
    "rough_dielectric_pdf",
    "rough_dielectric_sample",
    "smith_g1_oriented",
]


def fresnel_dielectric(
    cos_i: torch.Tensor, eta: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Unpolarised Fresnel reflectance of a dielectric interface, from either side.

    Args:
        cos_i: (N,) signed cosine between the normal and the incident direction; negative
            means the direction lies inside (on the ``int_ior`` side).
        eta: relative index ``int_ior / ext_ior``.

    Returns:
        ``(F, cos_t, eta_it, eta_ti)``: reflectance (1 under total internal reflection, 0 when
        ``eta == 1``); signed cosine of the transmitted direction (opposite sign to ``cos_i``,
        0 under total internal reflection); relative index in the direction of travel and its
        reciprocal (the scale of the tangential components of the refracted direction).

    References:
        Mitsuba 3 ``fresnel()`` (``include/mitsuba/render/fresnel.h``).
    """
    outside = cos_i >= 0
    eta_it = torch.where(outside, cos_i.new_tensor(eta), cos_i.new_tensor(1.0 / eta))
    eta_ti = torch.where(outside, cos_i.new_tensor(1.0 / eta), cos_i.new_tensor(eta))
    cos_t2 = 1.0 - (1.0 - cos_i * cos_i) * eta_ti * eta_ti
    ci = cos_i.abs()
    ct = cos_t2.clamp(min=0.0).sqrt()
    a_s = (ci - eta_it * ct) / (ci + eta_it * ct).clamp(min=1e-30)
    a_p = (ct - eta_it * ci) / (ct + eta_it * ci).clamp(min=1e-30)
    f = 0.5 * (a_s * a_s + a_p * a_p)
    f = torch.where(ci == 0, torch.ones_like(f), f)
    if eta == 1.0:
        f = torch.zeros_like(f)
    return f, torch.where(outside, -ct, ct), eta_it, eta_ti


def reflect(w: torch.Tensor, m: torch.Tensor | None = None) -> torch.Tensor:
    """Mirror ``w`` about the normal ``m`` (N,3), or about +z when ``m`` is None."""
    if m is None:
        return w * w.new_tensor([-1.0, -1.0, 1.0])
    return 2.0 * (w * m).sum(1, keepdim=True) * m - w


def refract(w: torch.Tensor, cos_t: torch.Tensor, eta_ti: torch.Tensor, m: torch.Tensor | None = None) -> torch.Tensor:
    """Refract ``w`` through the normal ``m`` (or +z) given ``cos_t`` and ``eta_ti`` from :func:`fresnel_dielectric`.

    References:
        Mitsuba 3 ``refract()`` (``include/mitsuba/render/fresnel.h``).
    """
    if m is None:
        return torch.stack([-eta_ti * w[:, 0], -eta_ti * w[:, 1], cos_t], 1)
    return m * ((w * m).sum(1) * eta_ti + cos_t)[:, None] - w * eta_ti[:, None]


def _rgb(x: torch.Tensor) -> torch.Tensor:
    return x[:, None].expand(-1, 3)


def dielectric_eval(eta: float, wo: torch.Tensor, wi: torch.Tensor) -> torch.Tensor:
    """Smooth dielectric: 0 (N,3) for every pair, as both lobes are Dirac deltas (Mitsuba 3 ``dielectric``)."""
    return torch.zeros_like(wo)


def dielectric_pdf(eta: float, wo: torch.Tensor, wi: torch.Tensor) -> torch.Tensor:
    """Smooth dielectric: density 0 (N,) per unit solid angle for every pair (delta lobes only)."""
    return torch.zeros_like(wo[:, 0])


def dielectric_sample(eta: float, wo: torch.Tensor, u_lobe: torch.Tensor) -> BSDFSample:
    """Sample a smooth dielectric: reflect with probability ``F``, else refract (Snell's law).

    ``pdf`` is the discrete lobe probability (``F`` or ``1 - F``); ``weight`` is 1 for
    reflection and ``eta_ti^2`` for refraction (radiance transport); ``delta`` is True.

    References:
        Mitsuba 3 ``SmoothDielectric::sample`` (``src/bsdfs/dielectric.cpp``); pbrt-v4
        ``DielectricBxDF::Sample_f`` (``src/pbrt/bxdfs.h``).
    """
    f, cos_t, _, eta_ti = fresnel_dielectric(wo[:, 2], eta)
    sel_r = u_lobe.reshape(-1) <= f
    wi = torch.where(sel_r[:, None], reflect(wo), refract(wo, cos_t, eta_ti))
    pdf = torch.where(sel_r, f, 1.0 - f)
    valid = pdf > 0
    weight = torch.where(sel_r, torch.ones_like(f), eta_ti * eta_ti)
    weight = torch.where(valid, weight, torch.zeros_like(weight))
    return BSDFSample(wi, _rgb(weight), torch.where(valid, pdf, torch.zeros_like(pdf)), valid, torch.ones_like(valid))


def smith_g1_oriented(v: torch.Tensor, m: torch.Tensor, alpha: float, distribution: str = "ggx") -> torch.Tensor:
    """Smith ``G1(v, m)`` of ``distribution`` with Mitsuba's orientation test (0 unless ``v.m`` and ``v.z`` agree)."""
    ok = (v * m).sum(1) * v[:, 2] > 0
    return torch.where(ok, microfacet_g1(v, alpha, distribution), torch.zeros_like(v[:, 2]))


def ggx_g1_oriented(v: torch.Tensor, m: torch.Tensor, alpha: float) -> torch.Tensor:
    """:func:`smith_g1_oriented` for GGX."""
    return smith_g1_oriented(v, m, alpha, "ggx")


def _half_vector(eta: float, wo: torch.Tensor, wi: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Generalised half vector (Walter et al. 2007, eq. 16) in the upper hemisphere, reflect mask, ``eta_i/eta_o``."""
    reflect_ = wo[:, 2] * wi[:, 2] > 0
    eta_rel = torch.where(wo[:, 2] > 0, wo.new_tensor(eta), wo.new_tensor(1.0 / eta))
    scale = torch.where(reflect_, torch.ones_like(eta_rel), eta_rel)
    m = torch.nn.functional.normalize(wo + wi * scale[:, None], dim=1)
    m = torch.where((m[:, 2] < 0)[:, None], -m, m)
    return m, reflect_, eta_rel


def rough_dielectric_eval(
    alpha: float, eta: float, wo: torch.Tensor, wi: torch.Tensor, distribution: str = "ggx"
) -> torch.Tensor:
    """Rough dielectric BSDF times ``|cos theta_i|`` (N,3), reflection and transmission, both sides.

    ``distribution``: ``"ggx"`` or ``"beckmann"`` (Mitsuba 3's default).

    Reflection ``F D G / (4 |cos_o|)``; transmission: Walter et al. 2007, eq. 21, times the
    radiance scaling ``(eta_o / eta_i)^2``, which cancels its ``eta_i^2``, so that
    ``|(1-F) D G (wo.m)(wi.m) / (cos_o (wo.m + eta wi.m)^2)|`` with ``eta = eta_i / eta_o``
    (the index on ``wi``'s side over that on ``wo``'s). ``F = F(wo.m)``; ``G`` is Mitsuba's
    separable ``G1(wo, m) G1(wi, m)`` with its orientation tests (:func:`smith_g1_oriented`).

    References:
        Mitsuba 3 ``RoughDielectric::eval`` (``src/bsdfs/roughdielectric.cpp``), GGX, isotropic.
    """
    m, refl, eta_rel = _half_vector(eta, wo, wi)
    cos_o = wo[:, 2]
    dot_o, dot_i = (wo * m).sum(1), (wi * m).sum(1)
    d = microfacet_d(m, alpha, distribution)
    f = fresnel_dielectric(dot_o, eta)[0]
    g = smith_g1_oriented(wo, m, alpha, distribution) * smith_g1_oriented(wi, m, alpha, distribution)
    safe = torch.where(cos_o == 0, torch.ones_like(cos_o), cos_o)
    v_r = f * d * g / (4.0 * safe.abs())
    den = (dot_o + eta_rel * dot_i) ** 2
    v_t = ((1.0 - f) * d * g * dot_o * dot_i / (safe * den.clamp(min=1e-30))).abs()
    value = torch.where(refl, v_r, v_t)
    return _rgb(torch.where(cos_o != 0, value, torch.zeros_like(value)))


def _rough_pdf_terms(
    alpha: float,
    eta: float,
    wo: torch.Tensor,
    wi: torch.Tensor,
    m: torch.Tensor,
    refl: torch.Tensor,
    eta_rel: torch.Tensor,
    distribution: str = "ggx",
    visible: bool = True,
) -> torch.Tensor:
    """Visible-normal density of ``m`` times lobe probability times ``|dm/dwi|``, with Mitsuba's side filters."""
    dot_o, dot_i = (wo * m).sum(1), (wi * m).sum(1)
    ok = (wo[:, 2] != 0) & (dot_o * wo[:, 2] > 0) & (dot_i * wi[:, 2] > 0)
    sign = torch.where(wo[:, 2] < 0, -1.0, 1.0).to(wo.dtype)
    pdf_m = normal_pdf(wo * sign[:, None], m, alpha, distribution, visible)
    f = fresnel_dielectric(dot_o, eta)[0]
    prob = torch.where(refl, f, 1.0 - f)
    jac_r = 1.0 / (4.0 * dot_i).abs().clamp(min=1e-30)
    jac_t = (eta_rel * eta_rel * dot_i / ((dot_o + eta_rel * dot_i) ** 2).clamp(min=1e-30)).abs()
    pdf = pdf_m * prob * torch.where(refl, jac_r, jac_t)
    return torch.where(ok, pdf, torch.zeros_like(pdf))


def rough_dielectric_pdf(
    alpha: float, eta: float, wo: torch.Tensor, wi: torch.Tensor, distribution: str = "ggx", visible: bool = True
) -> torch.Tensor:
    """Density of ``wi`` (N,) per unit solid angle under :func:`rough_dielectric_sample`.

    ``D_wo(m) * (F or 1-F) * |dm/dwi|`` with the visible-normal density of the generalised half
    vector ``m`` and the half-vector Jacobians of Walter et al. 2007 (eqs. 14, 17).

    References:
        Mitsuba 3 ``RoughDielectric::pdf`` (``src/bsdfs/roughdielectric.cpp``, ``sample_visible=true``).
    """
    m, refl, eta_rel = _half_vector(eta, wo, wi)
    return _rough_pdf_terms(alpha, eta, wo, wi, m, refl, eta_rel, distribution, visible)


def rough_dielectric_sample(
    alpha: float,
    eta: float,
    wo: torch.Tensor,
    u_lobe: torch.Tensor,
    u2: torch.Tensor,
    distribution: str = "ggx",
    visible: bool = True,
) -> BSDFSample:
    """Sample a visible normal ``m`` (Heitz 2018) of ``±wo``, then reflect (probability ``F(wo.m)``) or refract.

    ``weight = G1(wi, m)`` for reflection and ``G1(wi, m) eta_ti^2`` for refraction (radiance
    transport), which equals ``rough_dielectric_eval / rough_dielectric_pdf``; ``pdf`` per unit
    solid angle of ``wi``; ``delta`` is False. ``u_lobe`` (N,) picks the lobe, ``u2`` (N,2) the normal.
    The normal is drawn by :func:`~torchrt.materials.microfacet.sample_visible_normal`, whose
    warp of ``u2`` differs from Mitsuba's (same distribution, different sample-to-direction map).

    References:
        Mitsuba 3 ``RoughDielectric::sample`` (``src/bsdfs/roughdielectric.cpp``, ``sample_visible=true``).
    """
    cos_o = wo[:, 2]
    sign = torch.where(cos_o < 0, -1.0, 1.0).to(wo.dtype)
    m = sample_normal(wo * sign[:, None], u2, alpha, distribution, visible)
    f, cos_t, eta_it, eta_ti = fresnel_dielectric((wo * m).sum(1), eta)  # eta_it: ior of wi's side / wo's
    sel_r = u_lobe.reshape(-1) <= f
    wi = torch.where(sel_r[:, None], reflect(wo, m), refract(wo, cos_t, eta_ti, m))
    pdf = _rough_pdf_terms(alpha, eta, wo, wi, m, sel_r, eta_it, distribution, visible)
    if visible:
        weight = smith_g1_oriented(wi, m, alpha, distribution) * torch.where(sel_r, torch.ones_like(f), eta_ti * eta_ti)
    else:  # the visible-normal cancellation does not hold: eval over pdf
        value = rough_dielectric_eval(alpha, eta, wo, wi, distribution)[:, 0]
        weight = torch.where(pdf > 0, value / pdf.clamp(min=1e-30), torch.zeros_like(pdf))
    valid = (cos_o != 0) & (weight > 0) & (pdf > 0)
    zero = torch.zeros_like(pdf)
    return BSDFSample(
        wi, _rgb(torch.where(valid, weight, zero)), torch.where(valid, pdf, zero), valid, torch.zeros_like(valid)
    )
