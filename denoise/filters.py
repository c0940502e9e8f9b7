"""Edge-aware spatial filters: SVGF's a-trous wavelet passes and a variance-driven joint bilateral cleanup.

**A-trous** (Schied et al. 2017, Sec. 4.4; Dammertz et al. 2010). Iteration ``i`` (stride ``s = 2^i``) averages
the 5x5 taps ``q = p + s (dx, dy)``, ``dx, dy in -2..2``, with the B3-spline weights ``h = (1/16, 1/4, 3/8, 1/4,
1/16)`` (outer product) times the edge-stopping weight::

    w(p, q) = exp(-|z_p - z_q| / (sigma_z |grad z_p . (p - q)| + eps_z)
                  - |l_p - l_q| / (sigma_l sqrt(g3x3(Var l)_p) + eps_l)) * max(0, n_p . n_q)^sigma_n

    c'(p) = sum h w c(q) / sum h w,     Var'(p) = sum h^2 w^2 Var(q) / (sum h w)^2

with the paper's ``sigma_z = 1``, ``sigma_n = 128``, ``sigma_l = 4`` and 5 iterations. The variance is filtered
alongside with squared weights and feeds the next iteration's luminance weight. Falcor's SVGF pass differs: 4
iterations by default, ``phiColor = 10`` for ``sigma_l`` (and ``sqrt(Var + 1e-10)`` in place of ``+ eps_l``), the
depth term ``|dz| / (max(fwidth z, 1e-8) * s * length(dx, dy))`` from hardware derivatives, and the kernel
``(1, 2/3, 1/6)``, the same B3 spline scaled by 8/3. See :mod:`denoise.guides` for the depth gradient, the background
and the clamped exponent (every exponent is clamped to >= -80 before ``exp``).

The implementation is vectorised over the image (:func:`denoise.guides.edge_aware_average`): each iteration
zero-pads its inputs once and loops over the 24 off-centre taps, each a strided view of the padded tensors, in
bands of rows that keep a tap's temporaries in cache; the centre has weight 1. Pass ``compile=True`` (or set
``DENOISE_COMPILE=1``) to run each pass through ``torch.compile``, which fuses the 24 taps into one loop. Shapes are
static, so there is one graph per stride and image size, each compiled on first use (about 25 s on this project's
CPU machine; inductor caches them on disk). Two alternatives were measured and dropped: dynamic shapes with the
strides folded into polyphase components (one graph, but 10 minutes to compile and slower than eager) and the taps
stacked on a tensor axis (inductor materialised the 25 copies; 4x slower than eager).

**Joint bilateral cleanup** (after the variance-driven bilateral cleanup of SEED's PICA PICA denoisers, GDC 2018;
Barré-Brisebois et al., Ray Tracing Gems 2019, ch. 25). SEED sizes the kernel by the pixel's variance; the mapping
used here is our own: a cross-bilateral filter whose spatial Gaussian ``exp(-|p - q|^2 / (2 sigma_p^2))`` widens with
the pixel's relative standard deviation, ``sigma_p = clamp(sigma_min + gain * sqrt(Var_p) / (|l_p| + eps),
sigma_min, sigma_max)``, and whose range weight
``exp(-|g_p - g_q|^2 / (2 sigma_g^2))`` compares guide features (normal, log depth, albedo, a background flag; see
:func:`bilateral_guide`), not the noisy colour. With a fixed sigma it is exactly ``kornia.filters.joint_bilateral_blur``
(L2 guide distance), which :func:`joint_bilateral` calls; the per-pixel sigma needs its own tap loop,
:func:`cross_bilateral`, which also drops out-of-image taps instead of reflecting the image.

References:
    C. Schied et al., "Spatiotemporal variance-guided filtering: real-time reconstruction for path-traced global
    illumination", HPG 2017.
    H. Dammertz, D. Sewtz, J. Hanika, H. Lensch, "Edge-avoiding A-trous wavelet transform for fast global
    illumination filtering", HPG 2010.
    C. Barré-Brisebois, H. Halén, G. Wihlidal, A. Lauritzen, J. Bekkers, T. Stachowiak, J. Andersson, "Hybrid
    rendering for real-time ray tracing", Ray Tracing Gems, ch. 25, 2019 (SEED, GDC 2018 "PICA PICA").
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable

import kornia
import torch

from denoise import native
from denoise.guides import EXP_MIN, Guides, edge_aware_average, pad, unit_vectors
from denoise.variance import prefilter_variance
from torchrt.channels import luminance

__all__ = [
    "B3_SPLINE",
    "atrous",
    "atrous_step",
    "bilateral_guide",
    "compile_enabled",
    "cross_bilateral",
    "joint_bilateral",
    "variance_bilateral",
    "variance_sigma",
]

B3_SPLINE = (1.0 / 16.0, 1.0 / 4.0, 3.0 / 8.0, 1.0 / 4.0, 1.0 / 16.0)
# flag value of the background channel in a bilateral guide: a surface/background pair then has a range exponent
# of at least 12^2 / 2 = 72 (weight below 1e-31) while exp stays on its fast path
_BACKGROUND_FLAG = 12.0


def compile_enabled(flag: bool | None = None) -> bool:
    """Whether to use ``torch.compile``: ``flag`` if given, else the environment variable ``DENOISE_COMPILE=1``."""
    if flag is not None:
        return bool(flag)
    return os.environ.get("DENOISE_COMPILE", "0").strip().lower() in ("1", "true", "yes", "on")


_B3_TAPS = tuple(
    (ky, kx, B3_SPLINE[ky + 2] * B3_SPLINE[kx + 2]) for ky in range(-2, 3) for kx in range(-2, 3) if ky or kx
)
_B3_CENTER = B3_SPLINE[2] * B3_SPLINE[2]


def _luminance_terms(
    illumination: torch.Tensor, variance: torch.Tensor, sigma_l: float, lum_eps: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Luminance of the input and ``-1 / (sigma_l sqrt(g3x3(Var)) + eps_l)`` of the luminance weight."""
    b, c, h, w = illumination.shape
    # the kernel needs exactly (B, 3, H, W) and (B, 1, H, W); other shapes broadcast in the tensor code
    same = tuple(variance.shape) == (b, 1, h, w)
    if c == 3 and same and native.usable(illumination, variance) and not torch.compiler.is_compiling():
        return native.luminance_terms_native(illumination, variance, sigma_l, lum_eps)
    if illumination.shape[1] == 3:
        lum = luminance(illumination, dim=1, keepdim=True)
    else:
        lum = illumination.mean(1, keepdim=True)
    return lum, (sigma_l * prefilter_variance(variance).sqrt() + lum_eps).reciprocal_().neg_()


def _step_tensors(
    illumination: torch.Tensor,
    variance: torch.Tensor,
    lum: torch.Tensor,
    neg_inv_l: torch.Tensor,
    depth: torch.Tensor,
    gradient: torch.Tensor,
    normal: torch.Tensor,
    label: torch.Tensor,
    depth_eps: torch.Tensor,
    slopes: torch.Tensor,
    stride: int,
    depth_scale: float,
    sigma_n: float,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """One a-trous pass over the whole image in one piece (the graph that ``torch.compile`` sees)."""
    g = Guides(depth, gradient, normal, label, depth_eps, slopes)
    return edge_aware_average(
        illumination, g, _B3_TAPS, _B3_CENTER, stride, depth_scale, sigma_n, variance, lum, neg_inv_l, band_rows=None
    )


_COMPILED: dict[str, Callable] = {}
_RECOMPILE_LIMIT = 64


def _compiled_step() -> Callable:
    """:func:`_step_tensors` through ``torch.compile`` (static shapes: one graph per stride and image size)."""
    if "step" not in _COMPILED:
        _COMPILED["step"] = torch.compile(_step_tensors, dynamic=False)
    return _COMPILED["step"]


def atrous_step(
    illumination: torch.Tensor,
    variance: torch.Tensor,
    guides: Guides,
    stride: int = 1,
    sigma_z: float = 1.0,
    sigma_n: float = 128.0,
    sigma_l: float = 4.0,
    lum_eps: float = 1e-4,
    compile: bool | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """One edge-avoiding a-trous iteration at ``stride`` (see the module docstring for the weights).

    Args:
        illumination: ``(B, C, H, W)`` image to filter (demodulated illumination; C = 3 uses its luminance for the
            luminance weight, other C their channel mean).
        variance: ``(B, 1, H, W)`` luminance variance of ``illumination``.
        guides: the frame's :class:`~denoise.guides.Guides`.
        stride: tap spacing ``2^i`` of iteration ``i``.
        sigma_z: depth weight scale (paper 1).
        sigma_n: normal weight exponent (paper 128).
        sigma_l: luminance weight scale in standard deviations (paper 4, Falcor 10).
        lum_eps: ``eps_l`` of the luminance weight, in luminance units.
        compile: use ``torch.compile``; None reads ``DENOISE_COMPILE``.

    Returns:
        ``(illumination, variance)`` after the iteration, same shapes.

    References:
        Schied et al. 2017, Sec. 4.4, Eqs. 2-5; Dammertz et al. 2010.

    Example:
        >>> from denoise.guides import make_guides
        >>> g = make_guides(torch.ones(1, 1, 8, 8), torch.ones(1, 3, 8, 8))
        >>> out, var = atrous_step(torch.full((1, 3, 8, 8), 0.5), torch.ones(1, 1, 8, 8), g, stride=2)
        >>> torch.allclose(out, torch.full_like(out, 0.5)), bool((var < 1).all())
        (True, True)
    """
    if illumination.ndim != 4 or variance.shape != (illumination.shape[0], 1, *illumination.shape[2:]):
        raise ValueError(
            f"illumination must be (B, C, H, W) and variance (B, 1, H, W); got {list(illumination.shape)} and "
            f"{list(variance.shape)}"
        )
    if guides.depth.shape[-2:] != illumination.shape[-2:] or guides.depth.shape[0] != illumination.shape[0]:
        raise ValueError(f"guides are for {list(guides.depth.shape)} but illumination is {list(illumination.shape)}")
    if compile_enabled(compile):
        lum, nil = _luminance_terms(illumination, variance, sigma_l, lum_eps)
        g = guides
        # one graph per stride and image size: more than dynamo's default limit of 8 for a handful of sizes
        with torch._dynamo.config.patch(recompile_limit=_RECOMPILE_LIMIT):
            return _compiled_step()(
                illumination,
                variance,
                lum,
                nil,
                g.depth,
                g.gradient,
                g.normal,
                g.label,
                g.depth_eps,
                g.slope_table(),
                stride,
                sigma_z * stride,
                sigma_n,
            )
    lum, nil = _luminance_terms(illumination, variance, sigma_l, lum_eps)
    out, var = edge_aware_average(
        illumination, guides, _B3_TAPS, _B3_CENTER, stride, sigma_z * stride, sigma_n, variance, lum, nil
    )
    return out, var  # type: ignore[return-value]


def atrous(
    illumination: torch.Tensor,
    variance: torch.Tensor,
    guides: Guides,
    iterations: int = 5,
    sigma_z: float = 1.0,
    sigma_n: float = 128.0,
    sigma_l: float = 4.0,
    lum_eps: float = 1e-4,
    compile: bool | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """``iterations`` a-trous passes at strides 1, 2, 4, ...: SVGF's spatial filter without the temporal part.

    Args:
        illumination: ``(B, C, H, W)`` image to filter.
        variance: ``(B, 1, H, W)`` its luminance variance.
        guides: the frame's guides.
        iterations: number of passes (paper 5, Falcor 4).
        sigma_z: depth weight scale.
        sigma_n: normal weight exponent.
        sigma_l: luminance weight scale.
        lum_eps: ``eps_l`` of the luminance weight.
        compile: use ``torch.compile``; None reads ``DENOISE_COMPILE``.

    Returns:
        ``(illumination, variance)`` after the last pass.

    References:
        Schied et al. 2017, Sec. 4.4.
    """
    if iterations < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations}")
    for i in range(iterations):
        illumination, variance = atrous_step(
            illumination, variance, guides, 2**i, sigma_z, sigma_n, sigma_l, lum_eps, compile
        )
    return illumination, variance


def bilateral_guide(
    normal: torch.Tensor | None = None,
    depth: torch.Tensor | None = None,
    albedo: torch.Tensor | None = None,
    sigma_normal: float = 0.2,
    sigma_depth: float = 0.05,
    sigma_albedo: float = 0.1,
) -> torch.Tensor:
    """Stack G-buffer features, each divided by its range sigma, into one guide for the bilateral filters.

    Channels: ``normal / sigma_normal`` (unit normals, so ``|dn| ~ angle``), ``log(depth) / sigma_depth`` (a
    difference of logs is the relative depth difference), ``albedo / sigma_albedo``, and a background flag (12 where
    ``depth`` is ``+inf``, where the normal and depth channels are 0) that keeps surface and background apart. With
    such a guide the range weight is ``exp(-|g_p - g_q|^2 / 2)``, i.e. ``sigma_guide = 1``.

    Args:
        normal: ``(B, 3, H, W)`` normals or None.
        depth: ``(B, 1, H, W)`` view z (``+inf`` background) or None.
        albedo: ``(B, 3, H, W)`` albedo or None.
        sigma_normal: range sigma on normal differences.
        sigma_depth: range sigma on relative depth differences.
        sigma_albedo: range sigma on albedo differences.

    Returns:
        ``(B, G, H, W)`` guide (G = 3 + 2 + 3 with all three features).

    Raises:
        ValueError: no feature given.
    """
    parts: list[torch.Tensor] = []
    background = None
    if depth is not None:
        background = torch.isposinf(depth)
    if normal is not None:
        n = unit_vectors(normal)
        if background is not None:
            n = torch.where(background, torch.zeros_like(n), n)
        parts.append(n / sigma_normal)
    if depth is not None:
        z = torch.where(background, torch.ones_like(depth), depth).abs().clamp_min(1e-20).log()
        z = torch.where(background, torch.zeros_like(z), z)
        parts += [z / sigma_depth, background.to(z.dtype) * _BACKGROUND_FLAG]
    if albedo is not None:
        parts.append(albedo / sigma_albedo)
    if not parts:
        raise ValueError("bilateral_guide needs at least one of normal, depth, albedo")
    dt = functools.reduce(torch.promote_types, [x.dtype for x in parts])
    return torch.cat([x.to(dt) for x in parts], dim=1)


def cross_bilateral(
    image: torch.Tensor,
    guide: torch.Tensor,
    sigma_space: float | torch.Tensor,
    radius: int,
    sigma_guide: float = 1.0,
) -> torch.Tensor:
    """Cross (joint) bilateral filter with a per-pixel spatial sigma; out-of-image taps are dropped.

    ``out(p) = sum_q w(p, q) image(q) / sum_q w(p, q)`` over ``|q - p|_inf <= radius`` inside the image, with
    ``w = exp(-|p - q|^2 / (2 sigma_p^2) - |g_p - g_q|^2 / (2 sigma_guide^2))`` (exponent clamped to >= -80).

    Args:
        image: ``(B, C, H, W)`` image to average.
        guide: ``(B, G, H, W)`` features for the range weight (``image`` itself gives the plain bilateral filter).
        sigma_space: spatial sigma in pixels, a float or a ``(B, 1, H, W)`` per-pixel tensor, positive.
        radius: window radius in pixels.
        sigma_guide: range sigma on the L2 guide distance.

    Returns:
        ``(B, C, H, W)`` filtered image.

    References:
        C. Tomasi, R. Manduchi, "Bilateral filtering for gray and color images", ICCV 1998; G. Petschnigg et al.,
        E. Eisemann, F. Durand, "Flash photography enhancement", SIGGRAPH 2004 (joint bilateral).

    Example:
        >>> img = torch.full((1, 3, 6, 6), 2.0)
        >>> torch.allclose(cross_bilateral(img, img, 1.5, 2), img)
        True
    """
    if image.ndim != 4 or guide.ndim != 4 or guide.shape[0] != image.shape[0] or guide.shape[2:] != image.shape[2:]:
        raise ValueError(
            f"image (B, C, H, W) and guide (B, G, H, W) must agree; got {list(image.shape)} and {list(guide.shape)}"
        )
    if radius < 0:
        raise ValueError(f"radius must be >= 0, got {radius}")
    h, w = image.shape[-2:]
    dt = image.dtype
    if isinstance(sigma_space, torch.Tensor):
        inv_s = 0.5 / sigma_space.to(dt).clamp_min(1e-6) ** 2
    else:
        if not sigma_space > 0:
            raise ValueError(f"sigma_space must be > 0, got {sigma_space}")
        inv_s = torch.full_like(image[:, :1], 0.5 / sigma_space**2)
    g = guide.to(dt)
    inv_g = 0.5 / sigma_guide**2
    r = radius
    ip, gp = pad(image, r), pad(g, r)
    inside = pad(torch.ones_like(image[:, :1]), r)
    acc = image.clone()
    wsum = torch.ones_like(image[:, :1])
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if dy == 0 and dx == 0:
                continue
            win = (slice(None), slice(None), slice(r + dy, r + dy + h), slice(r + dx, r + dx + w))
            e = (gp[win] - g).square_().sum(1, keepdim=True).mul_(inv_g)
            e.add_(inv_s, alpha=float(dy * dy + dx * dx))
            wq = e.clamp_(max=-EXP_MIN).neg_().exp_().mul_(inside[win])
            acc.addcmul_(ip[win], wq)
            wsum.add_(wq)
    return acc / wsum


def joint_bilateral(image: torch.Tensor, guide: torch.Tensor, sigma_space: float, radius: int) -> torch.Tensor:
    """Fixed-sigma joint bilateral filter by ``kornia.filters.joint_bilateral_blur`` (L2 guide distance).

    With a guide from :func:`bilateral_guide` (``sigma_guide = 1``) this is :func:`cross_bilateral` with a constant
    sigma, except at the image border, which kornia reflects.

    Args:
        image: ``(B, C, H, W)`` image to average.
        guide: ``(B, G, H, W)`` pre-scaled guide features.
        sigma_space: spatial sigma in pixels.
        radius: window radius (kernel size ``2 radius + 1``).

    Returns:
        ``(B, C, H, W)`` filtered image.
    """
    k = 2 * radius + 1
    return kornia.filters.joint_bilateral_blur(
        image,
        guide.to(image.dtype),
        (k, k),
        1.0,
        (sigma_space, sigma_space),
        border_type="reflect",
        color_distance_type="l2",
    )


def variance_sigma(
    variance: torch.Tensor,
    signal: torch.Tensor,
    sigma_min: float = 0.5,
    sigma_max: float = 3.0,
    gain: float = 1.5,
    eps: float = 1e-2,
) -> torch.Tensor:
    """Per-pixel spatial sigma that grows with the relative standard deviation ``sqrt(Var) / (|signal| + eps)``.

    Args:
        variance: ``(B, 1, H, W)`` variance of ``signal``.
        signal: ``(B, 1, H, W)`` the value whose variance it is (e.g. luminance).
        sigma_min: sigma of a noise-free pixel.
        sigma_max: largest sigma.
        gain: pixels of sigma per unit of relative standard deviation.
        eps: keeps the ratio finite on black pixels.

    Returns:
        ``(B, 1, H, W)`` ``clamp(sigma_min + gain * rel_std, sigma_min, sigma_max)``.
    """
    rel = variance.clamp_min(0.0).sqrt() / (signal.abs() + eps)
    return (sigma_min + gain * rel).clamp(sigma_min, sigma_max)


def variance_bilateral(
    image: torch.Tensor,
    variance: torch.Tensor,
    guide: torch.Tensor,
    sigma_min: float = 0.5,
    sigma_max: float = 3.0,
    gain: float = 1.5,
    radius: int | None = None,
) -> torch.Tensor:
    """SEED-style cleanup: a joint bilateral filter whose spatial sigma grows with the pixel's variance.

    Args:
        image: ``(B, C, H, W)`` image (demodulated illumination).
        variance: ``(B, 1, H, W)`` luminance variance of ``image`` (or of its channel mean when C != 3).
        guide: ``(B, G, H, W)`` pre-scaled features (:func:`bilateral_guide`).
        sigma_min: spatial sigma of a noise-free pixel, in pixels.
        sigma_max: largest spatial sigma.
        gain: sigma per unit relative standard deviation (:func:`variance_sigma`).
        radius: window radius; default ``ceil(2 sigma_max)``.

    Returns:
        ``(B, C, H, W)`` filtered image.

    References:
        Barré-Brisebois et al., "Hybrid rendering for real-time ray tracing", Ray Tracing Gems 2019, ch. 25 (SEED).
    """
    signal = luminance(image, dim=1, keepdim=True) if image.shape[1] == 3 else image.mean(1, keepdim=True)
    sigma = variance_sigma(variance, signal, sigma_min, sigma_max, gain)
    r = math.ceil(2 * sigma_max) if radius is None else radius
    return cross_bilateral(image, guide, sigma, r)
