"""Lessons on defending against error: clamping, outlier handling and path regularization (L14-L16)."""

from __future__ import annotations

import time
from pathlib import Path

import torch

from torchrt.rendering import render
from torchrt.scene.builtin import load_builtin
from torchrt.study.core import (
    LessonResult,
    efficiency_ratio,
    light_setup,
    mse,
    reference,
    render_full,
)

__all__ = ["FIREFLY_OPTIONS", "firefly_setup", "lesson_l14", "lesson_l15", "lesson_l16"]


#: Firefly lessons hide the light and its mirror images (seen through delta bounces from the camera),
#: whose edge pixels are noisy from pixel jitter alone: what is left are caustics and lit surfaces.
FIREFLY_OPTIONS = {"hide_emitters": "specular"}


def firefly_setup(quick: bool, cache_dir: Path | None) -> tuple[str, tuple[int, int], torch.Tensor, int]:
    """The firefly lessons' scene, resolution, reference and seeds."""
    res, ref_spp, seeds = light_setup(quick)
    res = (48, 48) if quick else (res[0], res[0])  # fireflies are rare: enough pixels to see them
    scene = "mirror_sphere_small_light"  # a small bright light: its caustic through the mirror makes fireflies
    ref = reference(scene, res, ref_spp * 4, cache_dir, integrator="path", max_depth=6, **FIREFLY_OPTIONS)
    return scene, res, ref, seeds


def lesson_l14(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L14: fireflies on the mirror-sphere scene at 16 and 64 spp; clamping each sample at 3."""
    t0 = time.perf_counter()
    scene, res, ref, seeds = firefly_setup(quick, cache_dir)
    kw = {"integrator": "path", "max_depth": 6, **FIREFLY_OPTIONS}
    fire, var, var_c, energy = {}, 0.0, 0.0, 0.0
    for spp in (16, 64):
        img = render_full(scene, res, spp, 1400, **kw)["color"]
        fire[spp] = int((img.mean(1) - ref.mean(1) > 1.0).sum())  # a speck brighter than the answer by 1
    for s in range(seeds):
        plain = render_full(scene, res, 16, 1500 + s, **kw)["color"]
        clamped = render_full(scene, res, 16, 1500 + s, clamp=3.0, clamp_indirect_only=True, **kw)["color"]
        var += mse(plain, ref) / seeds
        var_c += mse(clamped, ref) / seeds
        energy += float(clamped.mean() / ref.mean()) / seeds
    ratio = var / var_c
    fig = (f"firefly pixels (> reference + 1) {fire[16]} at 16 spp, {fire[64]} at 64 spp; clamping at 3: "
           f"variance {var:.4f} -> {var_c:.4f} ({ratio:.1f}x), {1 - energy:.0%} darker")  # fmt: skip
    seed = "clamping c = min(c, 3): 19.9x less variance, ~10% darker"
    return LessonResult("L14", f"{scene}, 16 spp, indirect light clamped", seed, fig,
                        ratio > 1.5 and energy < 1.0, {"variance_ratio": ratio, "energy_kept": energy,
                                                       "fireflies_16": fire[16], "fireflies_64": fire[64]},
                        time.perf_counter() - t0, res[0] * res[1] * 12 * (80 + 32 * seeds))  # fmt: skip


def lesson_l15(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L15: outlier handling beyond clamping, 16 spp: DeCoro et al. 2010 rejection and Zirr et al. 2018 re-weighting."""
    t0 = time.perf_counter()
    scene, res, ref, seeds = firefly_setup(quick, cache_dir)
    kw = {"integrator": "path", "max_depth": 6, **FIREFLY_OPTIONS}
    methods = ("decoro", "zirr")
    var, err, energy = 0.0, dict.fromkeys(methods, 0.0), dict.fromkeys(methods, 0.0)
    for s in range(seeds):
        plain = render_full(scene, res, 16, 1500 + s, **kw)["color"]
        var += mse(plain, ref) / seeds
        for m in methods:
            img = render_full(scene, res, 16, 1500 + s, outliers=m, **kw)["color"]
            err[m] += mse(img, ref) / seeds
            energy[m] += float(img.mean() / ref.mean()) / seeds
    ratio = {m: var / max(err[m], 1e-30) for m in methods}
    fig = "; ".join(f"{m}: variance {var:.4f} -> {err[m]:.4f} ({ratio[m]:.1f}x), energy kept {energy[m]:.0%}"
                    for m in methods)  # fmt: skip
    best = max(methods, key=lambda m: ratio[m])
    numbers = {f"{k}_{m}": v for m in methods for k, v in (("variance_ratio", ratio[m]), ("energy_kept", energy[m]))}
    return LessonResult("L15", f"{scene}, 16 spp", "fewer fireflies without a global darkening", fig,
                        ratio[best] > 1.2 and energy[best] > 0.9, {"variance_plain": var, **numbers},
                        time.perf_counter() - t0, res[0] * res[1] * 12 * 48 * seeds)  # fmt: skip


def lesson_l16(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L16: path regularization (Kaplanyan and Dachsbacher 2013) on the mirror-sphere scene, 16 spp."""
    t0 = time.perf_counter()
    scene, res, ref, seeds = firefly_setup(quick, cache_dir)
    kw = {"integrator": "path", "max_depth": 6, **FIREFLY_OPTIONS}
    var, var_r, energy = 0.0, 0.0, 0.0
    seconds = {"plain": 0.0, "regularized": 0.0}
    built = load_builtin(scene, resolution=res)
    built.build()
    render(built, spp=1, seed=0, **kw)  # warm-up: the renders below are timed alone
    for s in range(seeds):
        t = time.perf_counter()
        plain = render(built, spp=16, seed=1600 + s, **kw)["color"]
        seconds["plain"] += time.perf_counter() - t
        t = time.perf_counter()
        reg = render(built, spp=16, seed=1600 + s, regularize=0.5, **kw)["color"]
        seconds["regularized"] += time.perf_counter() - t
        var += mse(plain, ref) / seeds
        var_r += mse(reg, ref) / seeds
        energy += float(reg.mean() / ref.mean()) / seeds
    ratio = var / var_r
    eff = efficiency_ratio(var, seconds["plain"], var_r, seconds["regularized"])
    fig = (f"variance {var:.4f} -> {var_r:.4f} ({ratio:.1f}x; equal time {eff:.1f}x); mean {energy:.2f}x the "
           "reference (bias)")  # fmt: skip
    return LessonResult("L16", f"{scene}, 16 spp, roughness 0.5 x spp^-1/4", "9.8x less variance, no darkening",
                        fig, ratio > 1.2, {"variance_ratio": ratio, "mean_ratio": energy, "efficiency_ratio": eff,
                                           "seconds_plain": seconds["plain"] / seeds,
                                           "seconds_regularized": seconds["regularized"] / seeds},
                        time.perf_counter() - t0, res[0] * res[1] * 12 * 32 * seeds)  # fmt: skip
