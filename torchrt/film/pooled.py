"""Pooled variance estimates: a pixel borrows the sample variance of similar neighbours.

At a few samples per pixel a pixel's own sample variance is itself a noisy estimate, and worse,
a biased-looking one: a pixel that has not yet found the rare bright paths of its neighbourhood
(a caustic, a small light seen through glass) reports a small variance although its integrand is
as hard as its neighbours' (lesson L11). Adaptive sampling and denoising therefore pool
variance over neighbours that see the same surface, with weights from the auxiliary features of
a G-buffer, the cross-bilateral idea surveyed by Zwicker et al. 2015 (Sec. 4, feature-based
filter weights; Rousselle, Knaus and Zwicker 2012; Li, Wu and Chuang 2012).

:func:`pooled_variance` replaces each pixel's variance by a normalised weighted average over its
``(2r+1)^2`` neighbourhood, with::

    w(p, q) = exp(-d_n^2 / (2 sigma_n^2) - d_z^2 / (2 sigma_z^2) - d_a^2 / (2 sigma_a^2))
    d_n = 1 - n_p . n_q,   d_z = |z_p - z_q| / max(|z_p|, |z_q|),   d_a = ||a_p - a_q||

``w(p, p) = 1``. Background pixels (infinite depth) pool with background pixels only (weight 1
among themselves, 0 to and from surfaces), and no ``inf - inf`` is ever formed. The kernel is a
sum over padded shifts (out-of-image neighbours have weight 0), plain tensor code on any device.

:func:`correlation` (Pearson, or Spearman on ranks with ties averaged) is the study's measure of
how well a per-pixel error estimate predicts the true per-pixel error.

References:
    M. Zwicker, W. Jarosz, J. Lehtinen, B. Moon, R. Ramamoorthi, F. Rousselle, P. Sen, C. Soler,
    S.-E. Yoon, "Recent advances in adaptive sampling and reconstruction for Monte Carlo
    rendering", Computer Graphics Forum 34(2), 2015 (STAR).
    F. Rousselle, C. Knaus, M. Zwicker, "Adaptive rendering with non-local means filtering",
    ACM TOG 31(6), 2012.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from torchrt.channels import luminance

__all__ = ["CORRELATIONS", "correlation", "pooled_variance"]

CORRELATIONS = ("pearson", "spearman")


def _check_image(name: str, x: torch.Tensor, channels: int | None, height: int, width: int) -> None:
    """Raise a ValueError naming ``name`` unless ``x`` is (1, channels, height, width) floating point."""
    c = "C" if channels is None else str(channels)
    ok = x.ndim == 4 and x.shape[0] == 1 and tuple(x.shape[2:]) == (height, width)
    if not ok or (channels is not None and x.shape[1] != channels):
        raise ValueError(f"{name} must be (1, {c}, H, W) with H, W = {height}, {width}; got {list(x.shape)}")
    if not x.is_floating_point():
        raise ValueError(f"{name} must be a floating-point tensor, got {x.dtype}")


def _check_inputs(
    variance: torch.Tensor, normal: torch.Tensor, depth: torch.Tensor, albedo: torch.Tensor, radius: int
) -> None:
    if variance.ndim != 4 or variance.shape[0] != 1:
        raise ValueError(f"variance must be (1, C, H, W), got {list(variance.shape)}")
    h, w = variance.shape[2:]
    _check_image("variance", variance, None, h, w)
    _check_image("normal", normal, 3, h, w)
    _check_image("depth", depth, 1, h, w)
    _check_image("albedo", albedo, 3, h, w)
    if not bool(torch.isfinite(variance).all()):
        raise ValueError("variance has non-finite values (NaN or inf)")
    if bool((variance < 0).any()):
        raise ValueError("variance has negative values")
    if not bool(torch.isfinite(normal).all()):
        raise ValueError("normal has non-finite values (NaN or inf)")
    if not bool(torch.isfinite(albedo).all()):
        raise ValueError("albedo has non-finite values (NaN or inf)")
    if bool(torch.isnan(depth).any()) or bool(torch.isneginf(depth).any()):
        raise ValueError("depth has NaN or -inf values (use +inf for background pixels)")
    if not isinstance(radius, int) or radius < 0:
        raise ValueError(f"radius must be an int >= 0, got {radius!r}")


def pooled_variance(
    variance: torch.Tensor,
    normal: torch.Tensor,
    depth: torch.Tensor,
    albedo: torch.Tensor,
    radius: int = 2,
    sigma_normal: float = 0.1,
    sigma_depth: float = 0.05,
    sigma_albedo: float = 0.1,
    color: torch.Tensor | None = None,
    sigma_color: float = 0.25,
    pool_background: bool = False,
) -> torch.Tensor:
    """(1,C,H,W) variance averaged over each pixel's similar neighbours (feature-weighted pooling).

    Args:
        variance: (1,C,H,W) per-pixel variance (of the samples or of the mean), finite and >= 0.
        normal: (1,3,H,W) shading normals (normalised here; zero normals match nothing but themselves).
        depth: (1,1,H,W) depth, ``+inf`` for background pixels.
        albedo: (1,3,H,W) albedo (first-hit reflectance).
        radius: the neighbourhood is ``(2 radius + 1)^2`` pixels; 0 returns ``variance`` unchanged.
        sigma_normal: Gaussian width on ``1 - n.n'``.
        sigma_depth: Gaussian width on the relative depth difference ``|z - z'| / max(z, z')``.
        sigma_albedo: Gaussian width on the Euclidean albedo difference.
        color: optional (1,3,H,W) pixel means: neighbours must also look alike (the colour term
            of non-local means, Rousselle et al. 2012), a Gaussian of width ``sigma_color`` on
            ``|l_p - l_q| / (l_p + l_q + 0.01)`` of the mean luminances ``l``.
        sigma_color: see ``color``.
        pool_background: pool background pixels (infinite depth) among themselves; off by default:
            they have no features to compare, and their variance comes from the pixel footprint
            over the environment, which changes from pixel to pixel.

    Returns:
        The pooled variance, same shape and dtype as ``variance``; never NaN.

    Raises:
        ValueError: a wrong shape, NaN or inf (the message names the argument), negative variance,
            a negative radius or a non-positive sigma.

    Example:
        >>> v = torch.zeros(1, 1, 1, 5); v[..., 2] = 5.0
        >>> n = torch.zeros(1, 3, 1, 5); n[:, 2] = 1.0
        >>> z = torch.ones(1, 1, 1, 5); z[..., 4] = float("inf")
        >>> [round(x, 4) for x in pooled_variance(v, n, z, torch.zeros(1, 3, 1, 5), radius=1)[0, 0, 0].tolist()]
        [0.0, 1.6667, 1.6667, 2.5, 0.0]
    """
    _check_inputs(variance, normal, depth, albedo, radius)
    if color is not None:
        _check_image("color", color, 3, *variance.shape[2:])
        if not bool(torch.isfinite(color).all()):
            raise ValueError("color has non-finite values (NaN or inf)")
    sigmas = (("sigma_normal", sigma_normal), ("sigma_depth", sigma_depth), ("sigma_albedo", sigma_albedo),
              ("sigma_color", sigma_color))  # fmt: skip
    for name, s in sigmas:
        if not s > 0:
            raise ValueError(f"{name} must be > 0, got {s}")
    if radius == 0:
        return variance.clone()
    dt = variance.dtype
    h, w = variance.shape[2:]
    n = normal.to(dt)
    n = n / torch.linalg.vector_norm(n, dim=1, keepdim=True).clamp(min=1e-12)
    background = torch.isposinf(depth)
    z = torch.where(background, torch.zeros_like(depth), depth).to(dt)
    a = albedo.to(dt)
    lum = None
    if color is not None:
        c = color.to(dt).clamp(min=0.0)
        lum = luminance(c, dim=1, keepdim=True)
    valid = torch.ones(1, 1, h, w, dtype=dt, device=variance.device)

    def pad(x: torch.Tensor) -> torch.Tensor:
        return F.pad(x, (radius, radius, radius, radius))

    vp, np_, zp, ap, bp, okp = pad(variance), pad(n), pad(z), pad(a), pad(background.to(dt)), pad(valid)
    lp = pad(lum) if lum is not None else None
    bg = background.to(dt)
    both_bg = 1.0 if pool_background else 0.0
    inv_n, inv_z, inv_a = 0.5 / sigma_normal**2, 0.5 / sigma_depth**2, 0.5 / sigma_albedo**2
    inv_c = 0.5 / sigma_color**2
    num = variance.clone()  # the centre, weight 1
    den = torch.ones_like(valid)
    for dy in range(2 * radius + 1):
        for dx in range(2 * radius + 1):
            if dy == radius and dx == radius:
                continue
            win = (slice(None), slice(None), slice(dy, dy + h), slice(dx, dx + w))
            nq, zq, aq, bq = np_[win], zp[win], ap[win], bp[win]
            d_n = 1.0 - (n * nq).sum(1, keepdim=True)
            d_z = (z - zq).abs() / torch.maximum(z.abs(), zq.abs()).clamp(min=torch.finfo(dt).tiny)
            d_a2 = ((a - aq) ** 2).sum(1, keepdim=True)
            arg = d_n * d_n * inv_n + d_z * d_z * inv_z + d_a2 * inv_a
            if lum is not None:
                d_c = (lum - lp[win]).abs() / (lum + lp[win] + 1e-2)
                arg = arg + d_c * d_c * inv_c
            surface = torch.exp(-arg.clamp(max=80.0))  # a clamped exponent: CPU exp is slow far below -88
            # both background: pool_background; exactly one background: 0; both surfaces: the feature weight
            wgt = torch.where(bg + bq > 0, bg * bq * both_bg, surface) * okp[win]
            num = num + wgt * vp[win]
            den = den + wgt
    return num / den


def _ranks(x: torch.Tensor) -> torch.Tensor:
    """Ranks 1..n of a flat tensor, ties given their average rank (as Spearman's coefficient wants)."""
    _, inverse, counts = torch.unique(x, sorted=True, return_inverse=True, return_counts=True)
    start = torch.cumsum(counts, 0) - counts
    return (start + (counts + 1) / 2.0).to(torch.float64)[inverse]


def correlation(a: torch.Tensor, b: torch.Tensor, method: str = "pearson", mask: torch.Tensor | None = None) -> float:
    """Correlation over pixels of two images of equal size (e.g. estimated and true per-pixel error).

    Args:
        a: any shape; flattened.
        b: as many elements as ``a``.
        method: ``"pearson"`` (linear) or ``"spearman"`` (Pearson on ranks, ties averaged; insensitive
            to monotone transforms, so a variance and its square root correlate alike).
        mask: optional boolean tensor of ``a``'s size: only these pixels count.

    Returns:
        The coefficient in [-1, 1] (float64 arithmetic).

    Raises:
        ValueError: sizes differ, fewer than 2 values, non-finite values, or a constant input.

    Example:
        >>> x = torch.tensor([1.0, 2.0, 3.0, 4.0])
        >>> [round(c, 12) for c in (correlation(x, 2 * x + 1), correlation(x, x**3, "spearman"), correlation(x, -x))]
        [1.0, 1.0, -1.0]
    """
    if method not in CORRELATIONS:
        raise ValueError(f"unknown correlation {method!r}; available: {', '.join(CORRELATIONS)}")
    if a.numel() != b.numel():
        raise ValueError(f"a and b must have as many elements, got {a.numel()} and {b.numel()}")
    x, y = a.reshape(-1).double(), b.reshape(-1).to(a.device).double()
    if mask is not None:
        if mask.numel() != a.numel():
            raise ValueError(f"mask must have {a.numel()} elements, got {mask.numel()}")
        keep = mask.reshape(-1).to(device=a.device, dtype=torch.bool)
        x, y = x[keep], y[keep]
    if x.numel() < 2:
        raise ValueError(f"correlation needs at least 2 values, got {x.numel()}")
    for name, v in (("a", x), ("b", y)):
        if not bool(torch.isfinite(v).all()):
            raise ValueError(f"{name} has non-finite values (NaN or inf)")
    if method == "spearman":
        x, y = _ranks(x), _ranks(y)
    x, y = x - x.mean(), y - y.mean()
    sx, sy = float(torch.linalg.vector_norm(x)), float(torch.linalg.vector_norm(y))
    for name, s in (("a", sx), ("b", sy)):
        if s == 0:
            raise ValueError(f"{name} is constant; its correlation is undefined")
    return max(-1.0, min(1.0, float((x * y).sum()) / (sx * sy)))
