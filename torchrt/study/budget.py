"""Lessons on spending the ray budget where it is useful: variance estimates and adaptive sampling (L9-L11)."""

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
    reference,
    render_full,
    tonemapped_relmse,
)

__all__ = ["lesson_l9", "lesson_l10", "lesson_l11"]


def lesson_l9(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L9: the per-pixel variance estimate at 4 spp (glossy bunny under the sky) against the true error."""
    from torchrt.film.pooled import correlation

    t0 = time.perf_counter()
    res, ref_spp, seeds = light_setup(quick)
    res = (res[0], res[0])
    scene = "glossy_envmap"
    ref = reference(scene, res, ref_spp, cache_dir, integrator="path", max_depth=4)
    out = render_full(scene, res, 4, 900, integrator="path", max_depth=4)
    est = out["variance"].mean(1)
    err = (out["color"] - ref).pow(2).mean(1)
    missed = err > 10 * est  # the estimate is off by more than 10x: paths it has not found
    share = float(err[missed].sum() / err.sum().clamp(min=1e-30))
    rho = correlation(est, err, method="spearman")
    fig = (f"rank correlation of the variance estimate with the true squared error {rho:.2f}; pixels whose estimate "
           f"is 10x too low: {float(missed.float().mean()):.0%}, holding {share:.0%} of the error")  # fmt: skip
    return LessonResult("L9", f"{scene}, 4 spp", "variance image shows spikes, misses blurry reflections", fig,
                        rho > 0.2 and share > 0.01, {"rank_correlation": rho, "missed_error_share": share,
                                                     "missed_pixels": float(missed.float().mean())},
                        time.perf_counter() - t0, res[0] * res[1] * 8 * seeds)  # fmt: skip


def lesson_l10(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L10: adaptive (budget-driven) vs uniform spp at equal total samples; quality-driven savings."""
    from torchrt.film.adaptive import AdaptiveOptions

    t0 = time.perf_counter()
    res, ref_spp, seeds = light_setup(quick)
    res = (res[0], res[0])
    scene, kw = "glossy_envmap", {"integrator": "path", "max_depth": 4}
    ref = reference(scene, res, ref_spp, cache_dir, **kw)
    spp = 16

    # one scene, built and rendered once before timing: the same images as fresh loads, timed alone
    built = load_builtin(scene, resolution=res)
    built.build()
    render(built, spp=1, seed=0, **kw)
    seconds: dict[str, float] = {}

    def error(s: int, adaptive: AdaptiveOptions | None, label: str) -> float:
        t = time.perf_counter()
        out = render(built, spp=spp, seed=1000 + s, adaptive=adaptive, **kw)["color"]
        seconds[label] = seconds.get(label, 0.0) + (time.perf_counter() - t) / seeds
        return tonemapped_relmse(out, ref)

    uni = sum(error(s, None, "uniform") for s in range(seeds)) / seeds
    ada = sum(error(s, AdaptiveOptions(mode="budget", min_spp=4, passes=3), "adaptive") for s in range(seeds)) / seeds
    pool = sum(error(s, AdaptiveOptions(mode="budget", min_spp=4, passes=3, pooled=True), "pooled")
               for s in range(seeds)) / seeds  # fmt: skip
    eff = efficiency_ratio(uni, seconds["uniform"], ada, seconds["adaptive"])
    # At 4 samples a pixel that has not found the glossy highlight looks converged: start at 8 and
    # decide on the pooled variance (lesson L11), or quality mode stops too early where it matters.
    quality = AdaptiveOptions(mode="quality", target=1e-3, min_spp=8, max_spp=256, step=4, pooled=True)
    q = render_full(scene, res, spp, 1100, adaptive=quality, **kw)
    q_err, q_spp = tonemapped_relmse(q["color"], ref), float(q["spp"].mean())
    equal_uniform = spp * uni / max(q_err, 1e-30)  # uniform spp with the same relMSE (error ~ 1/spp)
    ratio, ratio_pool = uni / ada, uni / pool
    fig = (f"tone-mapped relMSE at 16 spp: uniform {uni:.5f}, budget-adaptive {ada:.5f} ({ratio:.2f}x, equal time "
           f"{eff:.2f}x; on pooled "
           f"variance {ratio_pool:.2f}x); quality-driven: {q_spp:.1f} spp on average for {q_err:.5f}, uniform needs "
           f"about {equal_uniform:.0f} spp ({1 - q_spp / equal_uniform:.0%} saved)")  # fmt: skip
    return LessonResult("L10", f"{scene}, path, max depth 4", "more samples where error is high", fig,
                        ratio > 1.0 and q_spp < equal_uniform,
                        {"error_ratio": ratio, "error_ratio_pooled": ratio_pool, "quality_spp": q_spp,
                         "uniform_spp_equal": equal_uniform, "efficiency_ratio": eff,
                         "seconds_uniform": seconds["uniform"], "seconds_adaptive": seconds["adaptive"]},
                        time.perf_counter() - t0, res[0] * res[1] * 5 * (3 * seeds * spp + int(q_spp)))  # fmt: skip


def lesson_l11(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L11: pooled (feature-weighted neighbourhood) vs per-pixel variance, as predictors of the expected error.

    The expected squared error of a pixel is estimated, for each render, from the other renders
    (leave one out), so that neither estimate is scored against its own noise.
    """
    from torchrt.film.pooled import correlation, pooled_variance

    t0 = time.perf_counter()
    res, ref_spp, seeds = light_setup(quick)
    res = (res[0], res[0])
    scene = "glossy_envmap"
    ref = reference(scene, res, ref_spp, cache_dir, integrator="path", max_depth=4)
    renders = 4 * seeds
    est_px, est_pool, err = [], [], []
    for s in range(renders):
        out = render_full(scene, res, 4, 1200 + s, integrator="path", max_depth=4)
        err.append((out["color"] - ref).pow(2).mean(1))
        est_px.append(out["variance"].mean(1))
        pooled = pooled_variance(out["variance"], out["normal"], out["depth"], out["albedo"], color=out["color"])
        est_pool.append(pooled.mean(1))
    total = torch.stack(err).sum(0)
    rho_px, rho_pool = 0.0, 0.0
    for k in range(renders):
        expected = (total - err[k]) / (renders - 1)
        rho_px += correlation(est_px[k], expected, method="spearman") / renders
        rho_pool += correlation(est_pool[k], expected, method="spearman") / renders
    fig = (f"rank correlation with the expected squared error ({renders - 1} other renders): per-pixel "
           f"{rho_px:.2f}, pooled {rho_pool:.2f}")  # fmt: skip
    return LessonResult("L11", f"{scene}, 4 spp", "qualitative: pooling gives a better variance estimate", fig,
                        rho_pool > rho_px, {"correlation_pixel": rho_px, "correlation_pooled": rho_pool},
                        time.perf_counter() - t0, res[0] * res[1] * 5 * renders * 4)  # fmt: skip
