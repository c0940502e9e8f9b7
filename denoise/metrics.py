"""Image and sequence error metrics for the denoiser evaluation.

Conventions shared by every metric here:

- Images are ``(B, C, H, W)`` linear radiance; the result is a Python float, the mean over the batch of the
  per-image value (PSNR and FLIP are computed per image, then averaged).
- ``crop`` removes that many pixels from every border of both images before scoring (default 0): filters with
  wide kernels are treated fairly at the border when the same crop is used for every method.
- Outliers: a non-finite value in either image raises ``ValueError``; nothing is trimmed by default. relMSE can
  drop the brightest ``trim`` fraction of *reference* pixels (by luminance), e.g. ``trim=0.001`` for the
  top 0.1%, where a few fireflies of the reference would dominate the mean.
- PSNR and SSIM are computed on display values: linear radiance clipped to [0, 1], then sRGB-encoded
  (``kornia.color.linear_rgb_to_rgb``). relMSE and HDR-FLIP see the linear HDR values.

References:
    relMSE: Rousselle, Knaus, Zwicker, "Adaptive sampling and reconstruction using greedy error minimization",
    SIGGRAPH Asia 2011. SSIM: Wang, Bovik, Sheikh, Simoncelli, IEEE TIP 13(4), 2004 (``kornia.metrics.ssim``).
    FLIP: Andersson, Nilsson, Akenine-Möller, Oskarsson, Åström, Fairchild, "FLIP: a difference evaluator for
    alternating images", HPG 2020, and "Visualizing errors in rendered high dynamic range images", Eurographics
    2021 (HDR-FLIP; ``flip_evaluator``). Temporal stability: after Schied et al. 2017 (Sec. 6) and the temporal
    error of Schied et al., "Gradient estimation for real-time adaptive temporal filtering", HPG 2018.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import kornia
import torch

from torchrt.channels import luminance

__all__ = [
    "flip", "flip_available", "flip_map", "psnr", "reference_temporal_noise", "relmse", "ssim", "temporal_error",
    "temporal_rms", "to_srgb",
]  # fmt: skip



def _prepare(x: torch.Tensor, ref: torch.Tensor, crop: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Check a result/reference pair and crop its borders."""
    if not isinstance(x, torch.Tensor) or not isinstance(ref, torch.Tensor):
        raise ValueError("metrics take torch tensors")
    if x.ndim != 4 or x.shape != ref.shape:
        raise ValueError(
            f"image and reference must be (B, C, H, W) of one shape; got {list(x.shape)} and {list(ref.shape)}"
        )
    if crop < 0 or 2 * crop >= min(x.shape[-2:]):
        raise ValueError(f"crop must lie in [0, min(H, W) / 2), got {crop} for {list(x.shape[-2:])}")
    for name, t in (("image", x), ("reference", ref)):
        if not bool(torch.isfinite(t).all()):
            raise ValueError(f"{name} has non-finite values (NaN or inf); metrics do not trim them")
    if crop:
        x, ref = x[..., crop:-crop, crop:-crop], ref[..., crop:-crop, crop:-crop]
    dt = torch.promote_types(torch.promote_types(x.dtype, ref.dtype), torch.float32)
    return x.to(dt), ref.to(device=x.device, dtype=dt)


def _luma(x: torch.Tensor) -> torch.Tensor:
    if x.shape[1] == 3:
        return luminance(x, dim=1, keepdim=True)
    return x.mean(1, keepdim=True)


def relmse(x: torch.Tensor, ref: torch.Tensor, eps: float = 0.01, crop: int = 0, trim: float = 0.0) -> float:
    """Relative MSE: the mean over pixels and channels of ``(x - ref)^2 / (ref^2 + eps)``.

    Args:
        x: ``(B, C, H, W)`` result.
        ref: ``(B, C, H, W)`` reference.
        eps: keeps dark reference pixels from dominating (0.01, as in Rousselle et al. 2011).
        crop: border pixels removed before scoring.
        trim: fraction of the brightest reference pixels (by luminance, per image) left out; 0 keeps all.

    Returns:
        The relMSE (mean over the batch).

    Example:
        >>> ref = torch.ones(1, 3, 4, 4)
        >>> relmse(ref, ref), round(relmse(2 * ref, ref, eps=0.0), 6)
        (0.0, 1.0)
    """
    if not 0.0 <= trim < 1.0:
        raise ValueError(f"trim must lie in [0, 1), got {trim}")
    x, ref = _prepare(x, ref, crop)
    err = (x - ref).square() / (ref.square() + eps)
    if trim <= 0.0:
        return float(err.mean())
    b = x.shape[0]
    lum = _luma(ref).reshape(b, -1)
    keep_n = max(1, round(lum.shape[1] * (1.0 - trim)))
    order = lum.argsort(dim=1)[:, :keep_n]  # the darkest keep_n pixels of each image
    per_pixel = err.mean(1).reshape(b, -1)
    return float(per_pixel.gather(1, order).mean())


def to_srgb(x: torch.Tensor) -> torch.Tensor:
    """Display values: clip linear ``(B, 3, H, W)`` radiance to [0, 1] and apply the sRGB transfer curve."""
    return kornia.color.linear_rgb_to_rgb(x.clamp(0.0, 1.0))


def psnr(x: torch.Tensor, ref: torch.Tensor, crop: int = 0) -> float:
    """PSNR in dB of sRGB-encoded images clipped to [0, 1] (``kornia.metrics.psnr``, peak 1), mean over the batch.

    Returns ``inf`` for identical images.

    Example:
        >>> ref = torch.rand(1, 3, 8, 8, generator=torch.Generator().manual_seed(0))
        >>> psnr(ref, ref)
        inf
    """
    x, ref = _prepare(x, ref, crop)
    a, b = to_srgb(x), to_srgb(ref)
    values = [float(kornia.metrics.psnr(a[i : i + 1], b[i : i + 1], 1.0)) for i in range(a.shape[0])]
    return sum(values) / len(values)


def ssim(x: torch.Tensor, ref: torch.Tensor, window: int = 11, crop: int = 0) -> float:
    """Mean SSIM of sRGB-encoded images clipped to [0, 1] (``kornia.metrics.ssim``, Gaussian window 11, sigma 1.5).

    Example:
        >>> ref = torch.rand(1, 3, 16, 16, generator=torch.Generator().manual_seed(0))
        >>> round(ssim(ref, ref), 4)
        1.0
    """
    x, ref = _prepare(x, ref, crop)
    return float(kornia.metrics.ssim(to_srgb(x), to_srgb(ref), window).mean())


def flip_available() -> bool:
    """Whether ``flip-evaluator`` (HDR-FLIP) is installed."""
    try:
        import flip_evaluator  # noqa: F401
    except ImportError:
        return False
    return True


def flip(x: torch.Tensor, ref: torch.Tensor, crop: int = 0, ppd: float = 67.0) -> float:
    """Mean HDR-FLIP error (``flip_evaluator``, linear HDR input), averaged over the batch; 0 means identical.

    Args:
        x: ``(B, 3, H, W)`` result, linear radiance (negative values are clamped to 0).
        ref: ``(B, 3, H, W)`` reference.
        crop: border pixels removed before scoring.
        ppd: pixels per degree of visual angle (FLIP's default 67: a 0.7 m viewing distance from a 24" 4K display).

    Raises:
        ImportError: ``flip_evaluator`` is not installed.
        ValueError: bad shapes, non-finite values, a non-RGB image or ``ppd <= 0``.
    """
    try:
        import flip_evaluator
    except ImportError as err:
        raise ImportError(
            "HDR-FLIP needs NVIDIA's FLIP: pip install 'flip-evaluator>=1.7' (or pip install 'torchrt[oidn]')"
        ) from err
    if not ppd > 0:
        raise ValueError(f"ppd must be > 0, got {ppd}")
    x, ref = _prepare(x, ref, crop)
    if x.shape[1] != 3:
        raise ValueError(f"FLIP compares RGB images, got {x.shape[1]} channels")
    values = []
    for i in range(x.shape[0]):
        r = ref[i].clamp_min(0.0).permute(1, 2, 0).float().contiguous().cpu().numpy()
        t = x[i].clamp_min(0.0).permute(1, 2, 0).float().contiguous().cpu().numpy()
        _, mean, _ = flip_evaluator.evaluate(r, t, "HDR", applyMagma=False, parameters={"ppd": float(ppd)})
        values.append(float(mean))
    return sum(values) / len(values)


def temporal_error(results: Sequence[torch.Tensor], references: Sequence[torch.Tensor], crop: int = 0) -> float:
    """Temporal instability: mean ``|(x_t - x_{t-1}) - (r_t - r_{t-1})|`` of display luminance over a sequence.

    Each frame is clipped to [0, 1], sRGB-encoded (as for PSNR) and reduced to its Rec. 709 luminance; the change
    from frame to frame of the result is compared with that of the reference, so flicker that the reference does
    not have counts and motion that it has does not. The mean runs over pixels, frame pairs and the batch.

    Args:
        results: ``T >= 2`` frames ``(B, 3, H, W)`` of a method.
        references: the ``T`` reference frames.
        crop: border pixels removed before scoring.

    Returns:
        The temporal error (0 for the reference itself).

    Example:
        >>> refs = [torch.full((1, 3, 4, 4), v) for v in (0.1, 0.2, 0.3)]
        >>> temporal_error(refs, refs)
        0.0
    """
    if len(results) != len(references) or len(results) < 2:
        raise ValueError(f"need two sequences of equal length >= 2, got {len(results)} and {len(references)}")
    lum_x, lum_r = [], []
    for result, reference in zip(results, references, strict=True):
        x, r = _prepare(result, reference, crop)
        lum_x.append(_luma(to_srgb(x)) if x.shape[1] == 3 else _luma(x.clamp(0.0, 1.0)))
        lum_r.append(_luma(to_srgb(r)) if r.shape[1] == 3 else _luma(r.clamp(0.0, 1.0)))
    total = 0.0
    for t in range(1, len(lum_x)):
        total += float(((lum_x[t] - lum_x[t - 1]) - (lum_r[t] - lum_r[t - 1])).abs().mean())
    return total / (len(lum_x) - 1)


def _display_luma(x: torch.Tensor, crop: int) -> torch.Tensor:
    x, _ = _prepare(x, x, crop)
    return _luma(to_srgb(x)) if x.shape[1] == 3 else _luma(x.clamp(0.0, 1.0))


def temporal_rms(
    results: Sequence[torch.Tensor],
    halves_a: Sequence[torch.Tensor],
    halves_b: Sequence[torch.Tensor],
    crop: int = 0,
) -> float:
    """Temporal instability with the references' own noise removed: an RMS of display luminance.

    With ``d_t = x_t - x_{t-1}`` the result's frame-to-frame change and ``a_t``, ``b_t`` the changes of two
    independent half references (each of half the reference's samples), ::

        T^2 = mean_{t, p} (d_t - a_t) (d_t - b_t),      T = sqrt(max(T^2, 0))

    The two halves' noise is independent of each other and of the result, so the cross terms vanish in
    expectation and ``E[T^2] = mean (d_t - r_t)^2`` for the exact reference change ``r_t`` (up to the curvature of
    the display transform, second order in the halves' noise). A reference at any sample count therefore adds no
    floor, unlike :func:`temporal_error`, which compares against a noisy reference change. Images are clipped to
    [0, 1], sRGB-encoded and reduced to Rec. 709 luminance, as for :func:`temporal_error`.

    Example:
        >>> refs = [torch.full((1, 3, 4, 4), v) for v in (0.1, 0.2, 0.3)]
        >>> temporal_rms(refs, refs, refs)
        0.0
    """
    n = len(results)
    if n < 2 or len(halves_a) != n or len(halves_b) != n:
        raise ValueError(f"need three sequences of equal length >= 2, got {n}, {len(halves_a)}, {len(halves_b)}")
    x = [_display_luma(r, crop) for r in results]
    a = [_display_luma(r, crop) for r in halves_a]
    b = [_display_luma(r, crop) for r in halves_b]
    total = 0.0
    for t in range(1, n):
        d = x[t] - x[t - 1]
        total += float(((d - (a[t] - a[t - 1])) * (d - (b[t] - b[t - 1]))).mean())
    return math.sqrt(max(total / (n - 1), 0.0))


def reference_temporal_noise(
    halves_a: Sequence[torch.Tensor], halves_b: Sequence[torch.Tensor], crop: int = 0
) -> float:
    """RMS of the noise in the frame-to-frame change of the averaged reference ``(a + b) / 2``.

    ``(a_t - b_t) / 2`` is the averaged reference's noise in frame ``t`` (each half's noise has equal variance), so
    the change's noise is estimated by ``((a_t - b_t) - (a_{t-1} - b_{t-1})) / 2``: the floor that
    :func:`temporal_error` has against that reference, and that :func:`temporal_rms` removes.
    """
    n = len(halves_a)
    if n < 2 or len(halves_b) != n:
        raise ValueError(f"need two sequences of equal length >= 2, got {n} and {len(halves_b)}")
    a = [_display_luma(r, crop) for r in halves_a]
    b = [_display_luma(r, crop) for r in halves_b]
    total = 0.0
    for t in range(1, n):
        total += float((((a[t] - b[t]) - (a[t - 1] - b[t - 1])) / 2).square().mean())
    return math.sqrt(total / (n - 1))


def flip_map(x: torch.Tensor, ref: torch.Tensor, ppd: float = 67.0) -> torch.Tensor:
    """(H, W) HDR-FLIP error map of the first image of the batch (``flip_evaluator``; 0 = identical)."""
    import flip_evaluator

    def hwc(t: torch.Tensor) -> object:
        return t[0].permute(1, 2, 0).float().clamp_min(0.0).contiguous().cpu().numpy()

    err, _, _ = flip_evaluator.evaluate(hwc(ref), hwc(x), "HDR", applyMagma=False, parameters={"ppd": float(ppd)})
    return torch.as_tensor(err).reshape(err.shape[0], err.shape[1])
