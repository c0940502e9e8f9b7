"""Plastic: a diffuse base under a smooth or GGX-rough dielectric coating (Mitsuba 3 ``plastic``, ``roughplastic``).

Both are one-sided (zero unless ``wo.z > 0`` and ``wi.z > 0``), with ``nonlinear=false`` and
``specular_reflectance = 1``. ``diffuse_reflectance`` is a (3,) or (N,3) tensor; the lobe
selection weight uses its mean over all elements, as Mitsuba uses the texture's mean.
``eta = int_ior / ext_ior`` is a python float. ``eval`` is the BSDF times ``cos theta_i``
(N,3); ``pdf`` is per unit solid angle of ``wi`` (N,).

References:
    Mitsuba 3 ``src/bsdfs/plastic.cpp``, ``src/bsdfs/roughplastic.cpp``,
    ``include/mitsuba/render/microfacet.h`` (``eval_transmittance``, ``eval_reflectance``),
    ``include/mitsuba/render/fresnel.h`` (``fresnel_diffuse_reflectance``);
    E. Heitz, "Sampling the GGX Distribution of Visible Normals", JCGT 7(4), 2018.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import torch

from torchrt.materials.dielectric import fresnel_dielectric, reflect, smith_g1_oriented
from torchrt.materials.microfacet import microfacet_d, microfacet_g1, normal_pdf, sample_normal, sample_visible_normal
from torchrt.materials.record import BSDFSample
from torchrt.sampling.warps import (
    square_to_cosine_hemisphere,
    square_to_cosine_hemisphere_pdf,
    square_to_uniform_disk_concentric,
)

__all__ = [
    "fresnel_diffuse_reflectance",
    "plastic_eval",
    "plastic_pdf",
    "plastic_sample",
    "rough_plastic_eval",
    "rough_plastic_pdf",
    "rough_plastic_sample",
    "rough_plastic_tables",
]

TRANSMITTANCE_RES = 64  # Mitsuba 3's MI_ROUGH_TRANSMITTANCE_RES


def fresnel_diffuse_reflectance(eta: float) -> float:
    """Hemispherical average ``2 int F(mu) mu dmu`` of the dielectric Fresnel reflectance ("Fdr").

    Fits by Egan and Hilgeman (1973) for ``eta < 1`` and d'Eon and Irving (2011) otherwise.

    References:
        Mitsuba 3 ``fresnel_diffuse_reflectance`` (``include/mitsuba/render/fresnel.h``).
    """
    if eta < 1.0:
        return -1.4399 * eta * eta + 0.7099 * eta + 0.6681 + 0.0636 / eta
    c = (0.919317, -3.4793, 6.75335, -7.80989, 4.98554, -1.36881)
    return sum(ci * eta**-k for k, ci in enumerate(c))


def _active(wo: torch.Tensor, wi: torch.Tensor) -> torch.Tensor:
    return (wo[:, 2] > 0) & (wi[:, 2] > 0)


def _specular_weight(diffuse_reflectance: torch.Tensor) -> torch.Tensor:
    """Mitsuba's ``specular_sampling_weight = s_mean / (d_mean + s_mean)`` with ``s_mean = 1``.

    ``d_mean`` is the mean over the colour channels of each lane's reflectance ((3,) for one
    material, (N,3) per lane), so a lane's weight never depends on the other lanes of a batch.
    """
    return 1.0 / (1.0 + diffuse_reflectance.mean(-1))


def _plastic_prob_diffuse(diffuse_reflectance: torch.Tensor, f_o: torch.Tensor) -> torch.Tensor:
    sw = _specular_weight(diffuse_reflectance).to(f_o.dtype)
    p_s, p_d = f_o * sw, (1.0 - f_o) * (1.0 - sw)
    return p_d / (p_s + p_d)


def plastic_eval(diffuse_reflectance: torch.Tensor, eta: float, wo: torch.Tensor, wi: torch.Tensor) -> torch.Tensor:
    """Diffuse part of smooth plastic times ``cos theta_i`` (N,3); the delta specular lobe is excluded.

    ``R / (1 - Fdr_int) * cos_i / pi * (1 - F(cos_o)) (1 - F(cos_i)) / eta^2`` with
    ``Fdr_int = fresnel_diffuse_reflectance(1 / eta)``.

    References:
        Mitsuba 3 ``SmoothPlastic::eval`` (``src/bsdfs/plastic.cpp``).
    """
    ok = _active(wo, wi)
    f_o = fresnel_dielectric(wo[:, 2], eta)[0]
    f_i = fresnel_dielectric(wi[:, 2], eta)[0]
    s = wi[:, 2].clamp(min=0.0) / math.pi * (1.0 - f_o) * (1.0 - f_i) / (eta * eta)
    s = torch.where(ok, s, torch.zeros_like(s))
    return diffuse_reflectance.to(wo.dtype) / (1.0 - fresnel_diffuse_reflectance(1.0 / eta)) * s[:, None]


def plastic_pdf(diffuse_reflectance: torch.Tensor, eta: float, wo: torch.Tensor, wi: torch.Tensor) -> torch.Tensor:
    """Density (N,) per unit solid angle of the diffuse lobe of :func:`plastic_sample`: ``P(diffuse) cos_i / pi``.

    References:
        Mitsuba 3 ``SmoothPlastic::pdf`` (``src/bsdfs/plastic.cpp``).
    """
    ok = _active(wo, wi)
    p_d = _plastic_prob_diffuse(diffuse_reflectance, fresnel_dielectric(wo[:, 2], eta)[0])
    pdf = p_d * square_to_cosine_hemisphere_pdf(wi, check_domain=True)
    return torch.where(ok, pdf, torch.zeros_like(pdf))


def plastic_sample(
    diffuse_reflectance: torch.Tensor, eta: float, wo: torch.Tensor, u_lobe: torch.Tensor, u2: torch.Tensor
) -> BSDFSample:
    """Sample smooth plastic: the mirror direction (delta) with probability ``P(specular)``, else cosine-weighted.

    ``P(specular) = F sw / (F sw + (1 - F)(1 - sw))`` with ``sw = 1 / (1 + mean(R))``. The
    specular sample has ``pdf = P(specular)`` (discrete), ``weight = F / P(specular)`` and
    ``delta`` True; the diffuse one has ``pdf = P(diffuse) cos_i / pi`` per unit solid angle.

    References:
        Mitsuba 3 ``SmoothPlastic::sample`` (``src/bsdfs/plastic.cpp``).
    """
    n = wo.shape[0]
    f_o = fresnel_dielectric(wo[:, 2], eta)[0]
    p_d = _plastic_prob_diffuse(diffuse_reflectance, f_o)
    p_s = 1.0 - p_d
    spec = u_lobe.reshape(-1) < p_s
    wi = torch.where(spec[:, None], reflect(wo), square_to_cosine_hemisphere(u2).to(wo.dtype))
    ok = _active(wo, wi)
    pdf = torch.where(spec, p_s, p_d * square_to_cosine_hemisphere_pdf(wi, check_domain=True))
    valid = ok & (pdf > 0)
    f_d = plastic_eval(diffuse_reflectance, eta, wo, wi) / pdf.clamp(min=1e-30)[:, None]
    w = torch.where(spec[:, None], (f_o / p_s.clamp(min=1e-30))[:, None].expand(n, 3), f_d.expand(n, 3))
    zero = torch.zeros_like(pdf)
    return BSDFSample(wi, torch.where(valid[:, None], w, zero[:, None]), torch.where(valid, pdf, zero), valid, spec)


def _gauss_legendre_square(res: int, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
    """Tensor-product Gauss-Legendre rule on ``[0,1]^2``: (res^2, 2) nodes and (res^2,) weights summing to 1."""
    x, w = np.polynomial.legendre.leggauss(res)
    x, w = torch.as_tensor(0.5 * x + 0.5, dtype=dtype), torch.as_tensor(0.5 * w, dtype=dtype)
    gy, gx = torch.meshgrid(x, x, indexing="ij")
    wy, wx = torch.meshgrid(w, w, indexing="ij")
    return torch.stack([gx.reshape(-1), gy.reshape(-1)], 1), (wx * wy).reshape(-1)


def _vndf_xz(wx: torch.Tensor, wz: torch.Tensor, disk: torch.Tensor, alpha: float) -> tuple[torch.Tensor, ...]:
    """GGX visible normals (K,Q) components, for directions ``(wx, 0, wz)`` (K,1) and concentric-disk points (Q,2).

    Heitz 2018's construction with the concentric disk and Mitsuba's tangent frame (the
    hemisphere point ``x T1 + y T2 + z V`` with ``T1 = (0, -1, 0)``), i.e. the same map of the sample
    square as Mitsuba 3's ``MicrofacetDistribution::sample`` for these directions, so that the
    quadrature below reproduces Mitsuba's tables rather than only the integrals they estimate.
    """
    length = torch.sqrt((alpha * wx) ** 2 + wz * wz)
    cos_t = wz / length
    sin_t = torch.sqrt((1.0 - cos_t * cos_t).clamp(min=0.0))
    dx, dy = disk[:, 0][None, :], disk[:, 1][None, :]
    s = 0.5 * (1.0 + cos_t)
    y = (1.0 - s) * torch.sqrt((1.0 - dx * dx).clamp(min=0.0)) + s * dy
    z = torch.sqrt((1.0 - dx * dx - y * y).clamp(min=0.0))
    nx, ny, nz = z * sin_t - y * cos_t, -dx.expand_as(y), (y * sin_t + z * cos_t).clamp(min=1e-30)
    mx, my = alpha * nx / nz, alpha * ny / nz
    inv = torch.rsqrt(mx * mx + my * my + 1.0)
    return mx * inv, my * inv, inv


def _g1_components(vx, vy, vz, dot_vm, alpha: float) -> torch.Tensor:
    """Mitsuba's ``smith_g1`` for GGX on component tensors: ``2 / (1 + sqrt(1 + alpha^2 tan^2))``, oriented."""
    xy = alpha * alpha * (vx * vx + vy * vy)
    g = 2.0 / (1.0 + torch.sqrt(1.0 + xy / (vz * vz).clamp(min=1e-300)))
    g = torch.where(xy == 0, torch.ones_like(g), g)
    return torch.where(dot_vm * vz > 0, g, torch.zeros_like(g))


def _interface_integral(
    alpha: float, eta: float, mu: torch.Tensor, transmit: bool, distribution: str = "ggx"
) -> torch.Tensor:
    """Directional transmittance (or reflectance) of a rough dielectric interface, by quadrature over visible normals.

    ``int D_wi(m) (1 - F(wi.m)) G1(wo, m) dm`` with ``wo`` refracted (or ``F G1`` with ``wo``
    reflected) for ``wi = (sqrt(1 - mu^2), 0, mu)``, on a Gauss-Legendre grid in the sample
    square of the visible-normal warp, ``32^2`` nodes for ``eta > 1`` and ``128^2`` otherwise,
    as Mitsuba 3's ``eval_transmittance`` / ``eval_reflectance`` (``include/mitsuba/render/microfacet.h``).
    """
    u, w = _gauss_legendre_square(32 if eta > 1 else 128, mu.dtype)
    if distribution != "ggx":
        return _interface_integral_vectors(alpha, eta, mu, transmit, distribution, u, w)
    disk = square_to_uniform_disk_concentric(u)
    wz = mu[:, None]
    wx = torch.sqrt(1.0 - wz * wz)
    mx, my, mz = _vndf_xz(wx, wz, disk, alpha)
    c = wx * mx + wz * mz
    f, cos_t, _, eta_ti = fresnel_dielectric(c, eta)
    if transmit:
        k = c * eta_ti + cos_t
        ox, oy, oz = mx * k - wx * eta_ti, my * k, mz * k - wz * eta_ti
        g = _g1_components(ox, oy, oz, ox * mx + oy * my + oz * mz, alpha)
        val = torch.where(oz * wz < 0, g * (1.0 - f), 0.0)
    else:
        ox, oy, oz = 2.0 * c * mx - wx, 2.0 * c * my, 2.0 * c * mz - wz
        val = torch.where(oz > 0, _g1_components(ox, oy, oz, c, alpha) * f, 0.0)
    return (val * w[None, :]).sum(1)


def _interface_integral_vectors(
    alpha: float, eta: float, mu: torch.Tensor, transmit: bool, distribution: str, u: torch.Tensor, w: torch.Tensor
) -> torch.Tensor:
    """:func:`_interface_integral` for any distribution, with its visible-normal warp of the quadrature nodes."""
    k, q = mu.shape[0], u.shape[0]
    wz = mu[:, None].expand(k, q).reshape(-1)
    wi = torch.stack([torch.sqrt(1.0 - wz * wz), torch.zeros_like(wz), wz], 1)
    m = sample_visible_normal(wi, u.repeat(k, 1), alpha, distribution)
    c = (wi * m).sum(1)
    f, cos_t, _, eta_ti = fresnel_dielectric(c, eta)
    if transmit:
        o = m * (c * eta_ti + cos_t)[:, None] - wi * eta_ti[:, None]
        val = torch.where(o[:, 2] * wz < 0, smith_g1_oriented(o, m, alpha, distribution) * (1.0 - f), 0.0)
    else:
        o = 2.0 * c[:, None] * m - wi
        g = microfacet_g1(o, alpha, distribution) * (c * o[:, 2] > 0)
        val = torch.where(o[:, 2] > 0, g * f, 0.0)
    return (val.reshape(k, q) * w[None, :]).sum(1)


@functools.lru_cache(maxsize=32)
def rough_plastic_tables(alpha: float, eta: float, distribution: str = "ggx") -> tuple[torch.Tensor, float]:
    """Mitsuba's precomputation for rough plastic, cached per ``(alpha, eta)``.

    Returns:
        ``(T, R_int)``: the external transmittance ``T(mu)`` (64,) float64 at
        ``mu = max(1e-6, linspace(0, 1, 64))``, and the internal diffuse reflectance
        ``R_int = 2 mean_mu(R(mu; 1/eta) mu)`` over the same nodes (Mitsuba's estimator).

    References:
        Mitsuba 3 ``RoughPlastic::parameters_changed`` (``src/bsdfs/roughplastic.cpp``).
    """
    mu = torch.linspace(0.0, 1.0, TRANSMITTANCE_RES, dtype=torch.float64).clamp(min=1e-6)
    t = _interface_integral(alpha, eta, mu, True, distribution)
    r_int = 2.0 * float((_interface_integral(alpha, 1.0 / eta, mu, False, distribution) * mu).mean())
    return t, r_int


def _lerp_table(table: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """Linear interpolation of a table sampled uniformly on ``[0, 1]`` (Mitsuba's ``lerp_gather``)."""
    table = table.to(device=x.device, dtype=x.dtype)
    x = x.clamp(0.0, 1.0) * (table.shape[0] - 1)
    idx = x.long().clamp(max=table.shape[0] - 2)
    t = x - idx.to(x.dtype)
    return table[idx] * (1.0 - t) + table[idx + 1] * t


def _rough_prob_specular(diffuse_reflectance: torch.Tensor, t_o: torch.Tensor) -> torch.Tensor:
    sw = _specular_weight(diffuse_reflectance).to(t_o.dtype)
    p_s, p_d = (1.0 - t_o) * sw, t_o * (1.0 - sw)
    return p_s / (p_s + p_d)


def _rough_plastic_eval_pdf(
    diffuse_reflectance: torch.Tensor, alpha: float, eta: float, wo: torch.Tensor, wi: torch.Tensor,
    distribution: str = "ggx",
    visible: bool = True,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Shared terms of :func:`rough_plastic_eval` and :func:`rough_plastic_pdf`: ``(eval (N,3), pdf (N,))``."""
    ok = _active(wo, wi)
    table, r_int = rough_plastic_tables(float(alpha), float(eta), distribution)
    h = torch.nn.functional.normalize(wo + wi, dim=1)
    cos_o = wo[:, 2].clamp(min=1e-30)
    d_g1 = microfacet_d(h, alpha, distribution) * smith_g1_oriented(wo, h, alpha, distribution) / (4.0 * cos_o)
    spec = fresnel_dielectric((wo * h).sum(1), eta)[0] * d_g1 * smith_g1_oriented(wi, h, alpha, distribution)
    if not visible:  # the specular lobe's density when normals are drawn by D cos (Mitsuba's sample_visible=false)
        d_g1 = normal_pdf(wo, h, alpha, distribution, False) / (4.0 * (wo * h).sum(1).abs().clamp(min=1e-30))
    t_o, t_i = _lerp_table(table, wo[:, 2]), _lerp_table(table, wi[:, 2])
    diff = wi[:, 2] / math.pi * t_o * t_i / (eta * eta)
    p_s = _rough_prob_specular(diffuse_reflectance, t_o)
    pdf = p_s * d_g1 + (1.0 - p_s) * square_to_cosine_hemisphere_pdf(wi, check_domain=True)
    spec, diff, pdf = (torch.where(ok, x, torch.zeros_like(x)) for x in (spec, diff, pdf))
    return spec[:, None] + diffuse_reflectance.to(wo.dtype) / (1.0 - r_int) * diff[:, None], pdf


def rough_plastic_eval(
    diffuse_reflectance: torch.Tensor, alpha: float, eta: float, wo: torch.Tensor, wi: torch.Tensor,
    distribution: str = "ggx", visible: bool = True,
) -> torch.Tensor:
    """Rough plastic times ``cos theta_i`` (N,3): GGX specular ``F D G / (4 cos_o)`` plus the diffuse term.

    Diffuse: ``R / (1 - R_int) * cos_i / pi * T(cos_o) T(cos_i) / eta^2`` with the tabulated
    external transmittance ``T`` and internal reflectance ``R_int`` of :func:`rough_plastic_tables`.

    References:
        Mitsuba 3 ``RoughPlastic::eval`` (``src/bsdfs/roughplastic.cpp``).
    """
    return _rough_plastic_eval_pdf(diffuse_reflectance, alpha, eta, wo, wi, distribution, visible)[0]


def rough_plastic_pdf(
    diffuse_reflectance: torch.Tensor, alpha: float, eta: float, wo: torch.Tensor, wi: torch.Tensor,
    distribution: str = "ggx", visible: bool = True,
) -> torch.Tensor:
    """Density (N,) per unit solid angle of :func:`rough_plastic_sample`, a mixture of two lobes.

    ``P(spec) D(h) G1(wo, h) / (4 cos_o) + (1 - P(spec)) cos_i / pi`` with
    ``P(spec) = (1 - T) sw / ((1 - T) sw + T (1 - sw))``, ``T = T(cos_o)``, ``sw = 1 / (1 + mean(R))``.

    References:
        Mitsuba 3 ``RoughPlastic::pdf`` (``src/bsdfs/roughplastic.cpp``, ``sample_visible=true``).
    """
    return _rough_plastic_eval_pdf(diffuse_reflectance, alpha, eta, wo, wi, distribution, visible)[1]


def rough_plastic_sample(
    diffuse_reflectance: torch.Tensor,
    alpha: float,
    eta: float,
    wo: torch.Tensor,
    u_lobe: torch.Tensor,
    u2: torch.Tensor,
    distribution: str = "ggx",
    visible: bool = True,
) -> BSDFSample:
    """Sample rough plastic: a GGX visible-normal reflection with probability ``P(spec)``, else cosine-weighted.

    ``pdf`` is the mixture density :func:`rough_plastic_pdf` per unit solid angle and
    ``weight = eval / pdf``; ``delta`` is False. The visible normal comes from
    :func:`~torchrt.materials.microfacet.ggx_sample_visible_normal` (not Mitsuba's warp of ``u2``).

    References:
        Mitsuba 3 ``RoughPlastic::sample`` (``src/bsdfs/roughplastic.cpp``).
    """
    table, _ = rough_plastic_tables(float(alpha), float(eta), distribution)
    p_s = _rough_prob_specular(diffuse_reflectance, _lerp_table(table, wo[:, 2]))
    spec = u_lobe.reshape(-1) < p_s
    m = sample_normal(wo, u2, alpha, distribution, visible)
    wi = torch.where(spec[:, None], reflect(wo, m), square_to_cosine_hemisphere(u2).to(wo.dtype))
    f, pdf = _rough_plastic_eval_pdf(diffuse_reflectance, alpha, eta, wo, wi, distribution, visible)
    valid = _active(wo, wi) & (pdf > 0)
    zero = torch.zeros_like(pdf)
    w = torch.where(valid[:, None], f / pdf.clamp(min=1e-30)[:, None], zero[:, None])
    return BSDFSample(wi, w, torch.where(valid, pdf, zero), valid, torch.zeros_like(valid))
