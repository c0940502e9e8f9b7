"""Temporal accumulation of illumination and luminance moments, and the per-pixel variance estimate of SVGF.

Each frame, the reprojected history is blended with the new frame by an exponential moving average
(Schied et al. 2017, Sec. 4.2 and 4.3)::

    c_i = alpha_c c_new + (1 - alpha_c) c_hist,     mu_i = alpha_m (l, l^2) + (1 - alpha_m) mu_hist
    alpha = max(1 / (n + 1), alpha_min),            n = reprojected history length (0 when disoccluded)

so the first frames after a disocclusion are a plain running mean and later ones forget at the rate ``alpha_min``
(paper 0.2 for both; Falcor uses 0.05 for the colour and 0.2 for the moments and caps the length at 32). The
temporal luminance variance is ``max(mu_2 - mu_1^2, 0)``. While fewer than 4 frames are accumulated the moments say
little, and the variance is estimated spatially instead, from moments averaged over a 7x7 neighbourhood with the
depth and normal edge-stopping weights (Sec. 4.3). The a-trous luminance weight reads the variance through a 3x3
Gaussian prefilter (Sec. 4.4, Eq. 5).

Falcor's ``SVGFFilterMoments`` differs from the paper in two ways that are not copied here: its spatial estimate
also weights neighbours by luminance (``phi = 10``) and replaces the illumination by its spatial average, and it
scales the spatial variance by ``4 / n`` to make up for the short history.

References:
    C. Schied et al., "Spatiotemporal variance-guided filtering: real-time reconstruction for path-traced global
    illumination", HPG 2017.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from denoise.guides import Guides, edge_aware_average
from torchrt.channels import luminance as channel_luminance

__all__ = [
    "accumulate",
    "estimate_variance",
    "luminance",
    "luminance_moments",
    "prefilter_variance",
    "spatial_variance",
    "temporal_variance",
]

def luminance(rgb: torch.Tensor) -> torch.Tensor:
    """``(B, 1, H, W)`` Rec. 709 luminance of a linear ``(B, 3, H, W)`` image (:func:`torchrt.channels.luminance`).

    Example:
        >>> luminance(torch.ones(1, 3, 1, 1)).item()
        1.0
    """
    return channel_luminance(rgb, dim=1, keepdim=True)


def luminance_moments(rgb: torch.Tensor) -> torch.Tensor:
    """``(B, 2, H, W)`` first and second moments ``(l, l^2)`` of a frame's luminance."""
    lum = luminance(rgb)
    return torch.cat([lum, lum * lum], dim=1)


def accumulate(
    color: torch.Tensor,
    moments: torch.Tensor,
    history_color: torch.Tensor,
    history_moments: torch.Tensor,
    history_len: torch.Tensor,
    alpha_color: float | torch.Tensor = 0.2,
    alpha_moments: float | torch.Tensor = 0.2,
    max_history: float = 32.0,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Blend a new frame into its reprojected history (exponential moving average).

    Args:
        color: ``(B, C, H, W)`` new illumination.
        moments: ``(B, 2, H, W)`` new luminance moments (:func:`luminance_moments`).
        history_color: ``(B, C, H, W)`` reprojected colour history.
        history_moments: ``(B, 2, H, W)`` reprojected moments.
        history_len: ``(B, 1, H, W)`` reprojected history length, 0 where disoccluded (the history is then unused).
        alpha_color: smallest colour blend weight (paper 0.2, Falcor 0.05), or a ``(B, 1, H, W)`` tensor of them
            (A-SVGF's per-pixel weights, :mod:`denoise.gradients`).
        alpha_moments: smallest moments blend weight (paper and Falcor 0.2), or a tensor like ``alpha_color``.
        max_history: cap of the history length (Falcor 32); it only bounds the stored count, since
            ``1 / n < alpha`` long before.

    Returns:
        ``(color, moments, history_len)``: accumulated colour and moments, and the new length ``min(n + 1, cap)``.

    References:
        Schied et al. 2017, Sec. 4.2 (Eq. 1) and 4.3.

    Example:
        >>> c = torch.full((1, 1, 1, 1), 4.0); m = torch.zeros(1, 2, 1, 1)
        >>> out, _, n = accumulate(c, m, torch.zeros_like(c), m, torch.ones_like(c))
        >>> out.item(), n.item()
        (2.0, 2.0)
    """
    n = (history_len + 1).clamp_max(max_history)
    inv = 1.0 / n
    a_c = torch.maximum(inv, torch.as_tensor(alpha_color, dtype=inv.dtype, device=inv.device)).to(color.dtype)
    a_m = torch.maximum(inv, torch.as_tensor(alpha_moments, dtype=inv.dtype, device=inv.device)).to(moments.dtype)
    fresh = history_len <= 0
    one = torch.ones((), dtype=color.dtype, device=color.device)
    a_c, a_m = torch.where(fresh, one, a_c), torch.where(fresh, one, a_m)
    out_c = torch.lerp(torch.where(fresh, color, history_color), color, a_c)
    out_m = torch.lerp(torch.where(fresh, moments, history_moments), moments, a_m)
    return out_c, out_m, n


def temporal_variance(moments: torch.Tensor) -> torch.Tensor:
    """``(B, 1, H, W)`` luminance variance ``max(mu_2 - mu_1^2, 0)`` from ``(B, 2, H, W)`` moments.

    Example:
        >>> temporal_variance(torch.tensor([2.0, 5.0]).view(1, 2, 1, 1)).item()
        1.0
    """
    m1, m2 = moments[:, 0:1], moments[:, 1:2]
    return (m2 - m1 * m1).clamp_min(0.0)


def spatial_variance(
    moments: torch.Tensor,
    guides: Guides,
    radius: int = 3,
    sigma_z: float = 1.0,
    sigma_n: float = 128.0,
    active: torch.Tensor | None = None,
) -> torch.Tensor:
    """Luminance variance from moments averaged over a ``(2r+1)^2`` neighbourhood with depth and normal weights.

    The weight of a neighbour is SVGF's ``w_z w_n`` (:func:`denoise.guides.edge_aware_average`) with a box kernel;
    neighbours outside the image or across a surface/background boundary get (practically) 0, the centre 1.

    Args:
        moments: ``(B, 2, H, W)`` luminance moments (one frame's, or the accumulated ones).
        guides: the frame's :class:`~denoise.guides.Guides`.
        radius: ``3`` gives the paper's 7x7 window.
        sigma_z: depth weight scale.
        sigma_n: normal weight exponent.
        active: ``(H, W)`` bool pixels where the estimate is needed (others may be skipped), or None for all.

    Returns:
        ``(B, 1, H, W)`` ``max(E[l^2] - E[l]^2, 0)`` over the weighted neighbourhood.

    References:
        Schied et al. 2017, Sec. 4.3 (spatial estimate while the history is shorter than 4 frames).

    Example:
        >>> from denoise.guides import make_guides
        >>> lum = torch.tensor([0.0, 2.0] * 8).view(1, 1, 4, 4)
        >>> g = make_guides(torch.ones(1, 1, 4, 4), torch.ones(1, 3, 4, 4))
        >>> v = spatial_variance(torch.cat([lum, lum**2], 1), g, radius=1)
        >>> round(v[0, 0, 1, 1].item(), 4)
        0.8889
    """
    taps = [(ky, kx, 1.0) for ky in range(-radius, radius + 1) for kx in range(-radius, radius + 1) if ky or kx]
    if not taps:
        return temporal_variance(moments)
    avg, _ = edge_aware_average(moments, guides, taps, 1.0, 1, sigma_z, sigma_n, active=active)
    return temporal_variance(avg)


def estimate_variance(
    moments: torch.Tensor,
    history_len: torch.Tensor,
    guides: Guides,
    min_history: float = 4.0,
    radius: int = 3,
    sigma_z: float = 1.0,
    sigma_n: float = 128.0,
) -> torch.Tensor:
    """SVGF's variance: temporal where ``history_len >= min_history``, spatial (:func:`spatial_variance`) elsewhere.

    The spatial estimate is computed only around the pixels that need it (per band of rows, between the first and
    last such column).

    Args:
        moments: ``(B, 2, H, W)`` accumulated luminance moments.
        history_len: ``(B, 1, H, W)`` frames accumulated (after this frame).
        guides: the frame's guides.
        min_history: history length from which the temporal estimate is trusted (paper 4).
        radius: spatial window radius (paper 3, 7x7).
        sigma_z: depth weight scale.
        sigma_n: normal weight exponent.

    Returns:
        ``(B, 1, H, W)`` luminance variance.

    References:
        Schied et al. 2017, Sec. 4.3.
    """
    var = temporal_variance(moments)
    short = history_len < min_history
    where = short.flatten(0, -3).any(dim=0)  # (H, W) pixels with a short history in some image of the batch
    if bool(where.any()):
        var = torch.where(short, spatial_variance(moments, guides, radius, sigma_z, sigma_n, where), var)
    return var


def prefilter_variance(variance: torch.Tensor) -> torch.Tensor:
    """3x3 Gaussian (binomial 1-2-1) blur of a ``(B, 1, H, W)`` variance, borders clamped (as texture reads).

    Example:
        >>> v = torch.zeros(1, 1, 3, 3); v[..., 1, 1] = 16.0
        >>> prefilter_variance(v)[0, 0].tolist()
        [[1.0, 2.0, 1.0], [2.0, 4.0, 2.0], [1.0, 2.0, 1.0]]

    References:
        Schied et al. 2017, Eq. 5 (``g_3x3``); Falcor ``computeVarianceCenter`` (weights 1/4, 1/8, 1/16).
    """
    k1 = torch.tensor([0.25, 0.5, 0.25], dtype=variance.dtype, device=variance.device)
    kernel = (k1[:, None] * k1[None, :]).view(1, 1, 3, 3)
    b, c, h, w = variance.shape
    if variance.numel() == 0:  # replicate padding refuses empty images
        return variance.clone()
    x = F.pad(variance.reshape(b * c, 1, h, w), (1, 1, 1, 1), mode="replicate")
    return F.conv2d(x, kernel).view(b, c, h, w)
