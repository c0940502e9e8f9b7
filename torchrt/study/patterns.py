"""Lessons on generating sample values carefully: low discrepancy, nets, blue noise, rare samples (L5-L8, L13)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import torch

from torchrt.sampling.samplers import Sampler
from torchrt.study.core import (
    DEFAULT_CACHE,
    LessonResult,
    ao_image,
    ao_setup,
    efficiency_ratio,
    light_setup,
    loglog_slope,
    reference,
    timed_variance_over_seeds,
    variance_over_seeds,
)

__all__ = [
    "L5_CONTRAST_SCENE", "L5_SCENE", "high_frequency_fraction", "is_net", "l2_star_discrepancy", "ld_variance_ratio",
    "lesson_l5", "lesson_l6", "lesson_l7", "lesson_l8",
    "lesson_l13", "pattern_image", "power_spectrum", "radial_power_spectrum",
]  # fmt: skip


#: L5's scene: the bunny lit from above and in front by a long skinny triangle light, as in the talk.
L5_SCENE = "bunny_long_light"
#: The same bunny lit from behind by a short one: little of the image in penumbra (the contrast row).
L5_CONTRAST_SCENE = "bunny_skinny_light"


def ld_variance_ratio(
    scene: str, res: tuple[int, int], spp: int, seeds: int, ref_spp: int, cache_dir: Path | None, base_seed: int = 200,
    **options: object,
) -> float:  # fmt: skip
    """Variance of independent over Sobol samples of ``scene`` (direct lighting) at ``spp``, ``seeds`` renders each."""
    ref = reference(scene, res, ref_spp, cache_dir, integrator="direct", **options)
    v = {s: variance_over_seeds(scene, res, spp, seeds, ref, "direct", sampler=s, base_seed=base_seed, **options)
         for s in ("independent", "sobol")}  # fmt: skip
    return v["independent"] / v["sobol"]


def lesson_l5(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L5: low-discrepancy (Sobol-Owen) vs independent samples at 16 spp: bunny under a long skinny triangle light.

    How much low discrepancy gains depends on how much of the image is in penumbra, where the
    pixel's integrand over the light is discontinuous (Owen-scrambled nets: variance about
    ``N^-1.5`` there, against ``N^-3`` for smooth integrands; Owen 1997). The talk's scene lights the bunny
    from above and in front with a long light, so most of the bunny is partly shadowed by itself;
    the contrast row lights it from behind with a short one (``bunny_skinny_light``), where the
    ratio is several times larger.
    """
    t0 = time.perf_counter()
    res, ref_spp, seeds = light_setup(quick)
    res = (res[0], res[0])
    scene = L5_SCENE
    ref = reference(scene, res, ref_spp, cache_dir, integrator="direct")
    spps = [2, 4, 8, 16]
    timed = {name: [timed_variance_over_seeds(scene, res, n, seeds, ref, "direct", sampler=name, base_seed=200)
                    for n in spps] for name in ("independent", "sobol")}  # fmt: skip
    out = {name: [v for v, _ in rows] for name, rows in timed.items()}
    ratio = out["independent"][-1] / out["sobol"][-1]
    eff = efficiency_ratio(*timed["independent"][-1], *timed["sobol"][-1])
    slopes = {k: loglog_slope(spps, [math.sqrt(v) for v in vs]) for k, vs in out.items()}
    halve = {k: 2 ** (-1 / v) for k, v in slopes.items()}  # sample-count factor that halves the RMSE
    contrast = ld_variance_ratio(L5_CONTRAST_SCENE, res, 16, seeds, ref_spp, cache_dir, base_seed=200)
    fig = (f"variance {ratio:.2f}x lower at 16 spp (equal time {eff:.2f}x); "
           f"RMSE slope independent {slopes['independent']:.2f}, "
           f"sobol {slopes['sobol']:.2f} ({halve['sobol']:.1f}x rays to halve the error); "
           f"lit from behind by a short light ({L5_CONTRAST_SCENE}): {contrast:.1f}x")  # fmt: skip
    seed = "variance 2.57x lower; ~2.5x rays to halve error (instead of 4x)"
    return LessonResult("L5", f"{scene}, direct lighting", seed,
                        fig, ratio > 1.2 and slopes["sobol"] < slopes["independent"],
                        {"variance_ratio_16spp": ratio, "efficiency_ratio_16spp": eff,
                         "variance_ratio_16spp_back_lit": contrast,
                         "seconds_per_sample_independent": timed["independent"][-1][1],
                         "seconds_per_sample_sobol": timed["sobol"][-1][1],
                         "error_slope_independent": slopes["independent"],
                         "error_slope_sobol": slopes["sobol"], "rays_to_halve_error_sobol": halve["sobol"]},
                        time.perf_counter() - t0, res[0] * res[1] * 3 * seeds * 2 * (sum(spps) + 16))  # fmt: skip


def is_net(points: torch.Tensor, m: int) -> dict[str, bool]:
    """Which elementary-interval splits ``2^a x 2^(m-a)`` of ``2^m`` points hold exactly one point each."""
    out = {}
    for a in range(m + 1):
        nx, ny = 2**a, 2 ** (m - a)
        cell = (points[:, 0] * nx).long() * ny + (points[:, 1] * ny).long()
        out[f"{nx}x{ny}"] = bool(torch.equal(torch.bincount(cell, minlength=2**m), torch.ones(2**m, dtype=torch.int64)))
    return out


def lesson_l6(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L6: 32 points stratified as 1x32, 2x16, ..., 32x1 (the (0,2)-sequence property)."""
    t0 = time.perf_counter()
    pix = torch.tensor([0])
    ok = {}
    for name in ("sobol", "pmj02", "independent"):
        s = Sampler(name, spp=32, seed=1)
        ok[name] = all(is_net(torch.cat([s.get_2d(pix, i, 0) for i in range(32)]).double(), 5).values())
    fig = ", ".join(f"{k}: {'all 6 splits' if v else 'fails'}" for k, v in ok.items())
    return LessonResult("L6", "32 points", "(0,2)-sequence property holds for every elementary interval", fig,
                        ok["sobol"] and ok["pmj02"] and not ok["independent"], {k: float(v) for k, v in ok.items()},
                        time.perf_counter() - t0)  # fmt: skip


def l2_star_discrepancy(points: torch.Tensor) -> float:
    """L2-star discrepancy of points in [0,1]^2 (Warnock's closed form)."""
    p = points.double()
    n = p.shape[0]
    a = (1 - p**2).prod(1).sum() / n
    b = (1 - torch.maximum(p[:, None, :], p[None, :, :])).prod(2).sum() / n**2
    return float(torch.sqrt((1.0 / 9.0 - a / 2.0 * 1.0 + b).clamp(min=0)))


def pattern_image(points: torch.Tensor, size: int = 256) -> torch.Tensor:
    """A (1,3,size,size) plot of 2D points: the first quarter red, the next quarter green, the rest white."""
    img = torch.zeros(1, 3, size, size)
    n = points.shape[0]
    colors = torch.tensor([[1.0, 0.2, 0.2], [0.2, 1.0, 0.2], [0.9, 0.9, 0.9], [0.9, 0.9, 0.9]])
    ix = (points[:, 0] * (size - 2)).long() + 1
    iy = ((1 - points[:, 1]) * (size - 2)).long() + 1
    for i in range(n - 1, -1, -1):
        c = colors[min(4 * i // n, 3)]
        img[0, :, iy[i] - 1 : iy[i] + 2, ix[i] - 1 : ix[i] + 2] = c[:, None, None]
    return img


def lesson_l7(quick: bool = False, cache_dir: Path | None = None, out_dir: Path | None = None) -> LessonResult:
    """L7: what patterns look like (PNG plots) and their discrepancy (L2-star) at 256 points."""
    t0 = time.perf_counter()
    from torchrt.io.png import write_png

    pix = torch.tensor([0])
    disc = {}
    folder = out_dir or (cache_dir or DEFAULT_CACHE) / "patterns"
    for name in ("independent", "stratified", "halton", "sobol", "pmj02"):
        s = Sampler(name, spp=256, seed=2)
        pts = torch.cat([s.get_2d(pix, i, 0) for i in range(256)])
        disc[name] = l2_star_discrepancy(pts)
        write_png(folder / f"pattern_{name}.png", pattern_image(pts), srgb=False)
    fig = (
        "L2* discrepancy at 256 points: " + ", ".join(f"{k} {v:.4f}" for k, v in disc.items()) + f"; plots in {folder}"
    )
    agrees = all(disc[k] < disc["independent"] for k in ("stratified", "halton", "sobol", "pmj02"))
    return LessonResult("L7", "sample plots", "qualitative: low discrepancy, blue noise, progressive prefixes", fig,
                        agrees, disc, time.perf_counter() - t0)  # fmt: skip


def high_frequency_fraction(err: torch.Tensor) -> float:
    """Fraction of the error image's energy above half the Nyquist frequency (radially)."""
    e = err.double() - err.double().mean()
    f = torch.fft.fftshift(torch.fft.fft2(e)).abs() ** 2
    h, w = e.shape
    fy = (torch.arange(h) - h // 2).double() / h
    fx = (torch.arange(w) - w // 2).double() / w
    r = torch.sqrt(fy[:, None] ** 2 + fx[None, :] ** 2)
    return float(f[r > 0.25].sum() / f.sum().clamp(min=1e-300))


def power_spectrum(err: torch.Tensor) -> torch.Tensor:
    """The centred periodogram ``|FFT(e - mean e)|^2 / (H W)`` of an (H, W) error image (float64).

    The zero frequency sits at ``(H // 2, W // 2)`` (``fftshift``); the mean is removed, so that
    entry is 0. White noise of variance ``s^2`` has an expected value of ``s^2`` at every other
    frequency, so spectra of images of different sizes compare directly.

    Example:
        >>> s = power_spectrum(torch.tensor([[1.0, -1.0], [1.0, -1.0]]))
        >>> s.tolist()  # all the energy at the horizontal Nyquist frequency
        [[0.0, 0.0], [4.0, 0.0]]
    """
    if err.ndim != 2:
        raise ValueError(f"err must be an (H, W) image, got shape {list(err.shape)}")
    e = err.double() - err.double().mean()
    return torch.fft.fftshift(torch.fft.fft2(e)).abs() ** 2 / e.numel()


def radial_power_spectrum(err: torch.Tensor | list[torch.Tensor], bins: int = 16) -> tuple[torch.Tensor, torch.Tensor]:
    """Radially averaged power spectrum of an error image, or the mean over several (the L8 plot).

    Frequencies are in cycles per pixel, radius ``sqrt(fx^2 + fy^2)`` over ``(0, 0.5]`` (0.5 is
    the Nyquist frequency along an axis; the corners beyond it are left out) cut into ``bins``
    equal rings. Blue noise has little power in the low rings and most in the high ones; white
    noise is flat.

    Args:
        err: an (H, W) error image, or a list of same-sized ones whose spectra are averaged
            (one periodogram is noisy: averaging renders with different seeds steadies it).
        bins: number of rings.

    Returns:
        ``(frequency, power)``: the ring centres and the mean power in each ring (float64, length
        ``bins``; a ring that holds no frequency of a small image is NaN).

    Example:
        >>> f, p = radial_power_spectrum(torch.ones(8, 8), bins=4)
        >>> f.tolist(), p.tolist()
        ([0.0625, 0.1875, 0.3125, 0.4375], [0.0, 0.0, 0.0, 0.0])
    """
    imgs = err if isinstance(err, list) else [err]
    if not imgs:
        raise ValueError("err must hold at least one image")
    if bins < 1:
        raise ValueError(f"bins must be >= 1, got {bins}")
    spec = sum(power_spectrum(e) for e in imgs) / len(imgs)
    h, w = spec.shape
    fy = (torch.arange(h) - h // 2).double() / h
    fx = (torch.arange(w) - w // 2).double() / w
    r = torch.sqrt(fy[:, None] ** 2 + fx[None, :] ** 2)
    keep = (r > 0) & (r <= 0.5)
    ring = (r[keep] / 0.5 * bins).ceil().long().clamp(1, bins) - 1
    total = torch.zeros(bins, dtype=torch.float64).index_add_(0, ring, spec[keep])
    count = torch.zeros(bins, dtype=torch.float64).index_add_(0, ring, torch.ones_like(spec[keep]))
    freq = (torch.arange(bins, dtype=torch.float64) + 0.5) * 0.5 / bins
    return freq, total / count


def lesson_l8(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L8: screen-space blue noise (ZSobol) vs per-pixel scrambled Sobol at equal spp."""
    t0 = time.perf_counter()
    res, ref_spp, seeds = ao_setup(quick)
    ref = reference("ao_bunny", res, ref_spp, cache_dir)
    hf, err = {}, {}
    for name in ("sobol", "zsobol"):
        imgs = [ao_image("ao_bunny", res, 1, name, 300 + s) for s in range(seeds * 2)]
        err[name] = sum(float((i - ref).abs().mean()) for i in imgs) / len(imgs)
        hf[name] = sum(high_frequency_fraction((i - ref)[0, 0]) for i in imgs) / len(imgs)
    ratio = err["zsobol"] / err["sobol"]
    fig = (f"mean error ratio zsobol/sobol {ratio:.2f}; high-frequency error energy {hf['sobol']:.2f} -> "
           f"{hf['zsobol']:.2f}")  # fmt: skip
    return LessonResult("L8", "ao_bunny, 1 spp", "same numeric error, error spectrum pushed to high frequencies", fig,
                        0.8 < ratio < 1.25 and hf["zsobol"] > hf["sobol"],
                        {"error_ratio": ratio, "hf_sobol": hf["sobol"], "hf_zsobol": hf["zsobol"]},
                        time.perf_counter() - t0, res[0] * res[1] * 2 * seeds * 4)  # fmt: skip


def lesson_l13(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L13: f(x) = 1 for x < 0.999, else 100: one rare large sample dominates the estimate."""
    t0 = time.perf_counter()
    exact = 0.999 + 0.001 * 100
    six = (5 * 1 + 100) / 6
    twelve = (11 * 1 + 100) / 12
    var = 0.999 * 1 + 0.001 * 100**2 - exact**2
    n = 100_000 if quick else 1_000_000
    s = Sampler("independent", spp=1, seed=7)
    x = s.get_1d(torch.arange(n), 0, 0).double()
    f = torch.where(x < 0.999, 1.0, 100.0)
    est = float(f.mean())
    p_outlier_6 = 1 - 0.999**6
    fig = (f"(1,1,1,1,1,100) -> {six:.2f}, with 6 more ones -> {twelve:.2f}; exact {exact:.3f}; "
           f"variance of f {var:.2f} (std error {math.sqrt(var / 6):.2f} at 6 samples; "
           f"P(a 100 among 6) = {p_outlier_6:.2%}); "
           f"{n:,} samples give {est:.3f}")  # fmt: skip
    agrees = abs(six - 17.5) < 1e-9 and abs(twelve - 9.25) < 1e-9 and abs(est - exact) < 5 * math.sqrt(var / n)
    return LessonResult("L13", "1D function, integral 1.099", "6 samples (1,1,1,1,1,100) give 17.5; 12 give 9.25", fig,
                        agrees, {"six": six, "twelve": twelve, "variance": var, "mc_estimate": est},
                        time.perf_counter() - t0, n)  # fmt: skip
