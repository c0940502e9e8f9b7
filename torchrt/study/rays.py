"""Lessons on choosing rays wisely: importance sampling and light selection (L1-L4, L12, L18)."""

from __future__ import annotations

import math
import time
from pathlib import Path

from torchrt.study.core import (
    LIGHT_OPTIONS,
    LessonResult,
    ao_image,
    ao_setup,
    efficiency_ratio,
    image,
    light_setup,
    loglog_slope,
    mse,
    reference,
    timed_variance_over_seeds,
    variance_over_seeds,
)

#: Lights per vertex of the splitting rows of L4 (the light BVH's split cut; benchmarks/bench_nee_splitting.py).
SPLIT_LIGHTS = 8

__all__ = ["SPLIT_LIGHTS", "lesson_l1", "lesson_l2", "lesson_l3", "lesson_l4", "lesson_l12", "lesson_l18"]


def lesson_l1(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L1: uniform vs cosine-weighted hemisphere sampling for AO at 4 spp."""
    t0 = time.perf_counter()
    res, ref_spp, seeds = ao_setup(quick)
    ref = reference("ao_bunny", res, ref_spp, cache_dir)

    def stats(mode: str, spp: int) -> tuple[float, float]:
        imgs = [ao_image("ao_bunny", res, spp, "independent", s, ao_sampling=mode) for s in range(seeds)]
        return (sum(float((i - ref).abs().mean()) for i in imgs) / seeds, sum(mse(i, ref) for i in imgs) / seeds)

    err_u, var_u = stats("uniform", 4)
    err_c, var_c = stats("cosine", 4)
    # the same images again, timed alone in a warm process, for the equal-time ratio
    timed = {m: timed_variance_over_seeds("ao_bunny", res, 4, seeds, ref, "ao", ao_sampling=m)
             for m in ("uniform", "cosine")}  # fmt: skip
    eff = efficiency_ratio(*timed["uniform"], *timed["cosine"])
    equal = None
    for n in range(4, 17):
        if stats("uniform", n)[1] <= var_c:
            equal = n
            break
    ratio = var_u / var_c
    fig = f"error {err_u:.3f} -> {err_c:.3f}; variance {var_u:.4f} -> {var_c:.4f} ({ratio:.2f}x, equal time " + (
        f"{eff:.2f}x); "
    ) + (
        f"{equal} uniform spp ~ 4 cosine spp" if equal else "more than 16 uniform spp ~ 4 cosine spp"
    )
    rays = res[0] * res[1] * 2 * seeds * (8 + sum(range(4, (equal or 16) + 1)))
    seed = "error 0.302 -> 0.229; variance 0.0912 -> 0.0524 (1.74x); 7 uniform spp ~ 4 cosine"
    return LessonResult("L1", "ao_bunny", seed,
                        fig, ratio > 1.0 and err_c < err_u,
                        {"variance_ratio": ratio, "efficiency_ratio": eff, "error_uniform": err_u,
                         "error_cosine": err_c,
                         "uniform_spp_equal_to_4_cosine": float(equal or 17)},
                        time.perf_counter() - t0, rays)  # fmt: skip


def lesson_l2(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L2: with independent samples variance falls as 1/N and error as 1/sqrt(N)."""
    t0 = time.perf_counter()
    res, ref_spp, seeds = ao_setup(quick)
    ref = reference("ao_bunny", res, ref_spp, cache_dir)
    spps = [1, 2, 4, 8] if quick else [1, 2, 4, 8, 16, 32]
    var = [
        sum(mse(ao_image("ao_bunny", res, n, "independent", 100 + s), ref) for s in range(seeds)) / seeds for n in spps
    ]
    v_slope = loglog_slope(spps, var)
    e_slope = loglog_slope(spps, [math.sqrt(v) for v in var])
    fig = f"variance slope {v_slope:.2f}, RMSE slope {e_slope:.2f} over spp {spps[0]}..{spps[-1]}"
    return LessonResult("L2", "ao_bunny", "2x samples = 1/2 variance (slope -1); 4x samples = 1/2 error (slope -1/2)",
                        fig, -1.3 < v_slope < -0.7 and -0.65 < e_slope < -0.35,
                        {"variance_slope": v_slope, "error_slope": e_slope}, time.perf_counter() - t0,
                        res[0] * res[1] * 2 * seeds * sum(spps))  # fmt: skip


def lesson_l3(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L3: sphere lights sampled uniformly by area vs by their subtended cone, two-light room, 4 spp (direct)."""
    t0 = time.perf_counter()
    res, ref_spp, seeds = light_setup(quick)
    scene = "two_sphere_lights"
    ref = reference(scene, res, ref_spp, cache_dir, integrator="direct", light_sampler="power", **LIGHT_OPTIONS)
    timed = {m: timed_variance_over_seeds(scene, res, 4, seeds, ref, "direct", sphere_sampling=m,
                                          light_sampler="uniform", base_seed=400, **LIGHT_OPTIONS)
             for m in ("area", "cone")}  # fmt: skip
    var = {m: v for m, (v, _) in timed.items()}
    ratio = var["area"] / var["cone"]
    eff = efficiency_ratio(*timed["area"], *timed["cone"])
    fig = (f"variance {var['area']:.4f} -> {var['cone']:.4f} ({ratio:.2f}x); equal time {eff:.2f}x "
           f"({timed['cone'][1] / timed['area'][1]:.2f}x the time per sample)")  # fmt: skip
    return LessonResult("L3", f"{scene}, 4 spp, uniform light choice", "variance 0.0888 -> 0.0306 (2.90x)", fig,
                        ratio > 1.2, {"variance_area": var["area"], "variance_cone": var["cone"],
                                      "variance_ratio": ratio, "seconds_per_sample_area": timed["area"][1],
                                      "seconds_per_sample_cone": timed["cone"][1], "efficiency_ratio": eff},
                        time.perf_counter() - t0, res[0] * res[1] * 3 * seeds * 8)  # fmt: skip


def lesson_l4(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L4: uniform vs light-BVH light selection (cone sampling) on the two-light room and on many lights."""
    t0 = time.perf_counter()
    res, ref_spp, seeds = light_setup(quick)
    scene = "two_sphere_lights"
    ref = reference(scene, res, ref_spp, cache_dir, integrator="direct", light_sampler="power", **LIGHT_OPTIONS)
    timed = {m: timed_variance_over_seeds(scene, res, 4, seeds, ref, "direct", light_sampler=m, base_seed=500,
                                          **LIGHT_OPTIONS) for m in ("uniform", "bvh")}  # fmt: skip
    timed["split"] = timed_variance_over_seeds(scene, res, 4, seeds, ref, "direct", light_sampler="bvh",
                                               split_lights=SPLIT_LIGHTS, base_seed=500, **LIGHT_OPTIONS)  # fmt: skip
    var = {m: v for m, (v, _) in timed.items()}
    eff = efficiency_ratio(*timed["uniform"], *timed["bvh"])
    var_area = variance_over_seeds(scene, res, 4, seeds, ref, "direct", light_sampler="uniform", sphere_sampling="area",
                         base_seed=500, **LIGHT_OPTIONS)  # fmt: skip
    ratio = var["uniform"] / var["bvh"]
    both = var_area / var["bvh"]
    numbers = {"variance_uniform": var["uniform"], "variance_bvh": var["bvh"], "variance_ratio": ratio,
               "l3_l4_together": both, "seconds_per_sample_uniform": timed["uniform"][1],
               "seconds_per_sample_bvh": timed["bvh"][1], "efficiency_ratio": eff,
               "split_variance_ratio": var["bvh"] / timed["split"][0],
               "split_efficiency_ratio": efficiency_ratio(*timed["bvh"], *timed["split"])}  # fmt: skip
    counts = [16, 256] if quick else [16, 256, 4096]
    growth = []
    for count in counts:
        opts = {"count": count}
        r = reference("many_lights", res, ref_spp, cache_dir, integrator="direct", scene_options=opts,
                      light_sampler="bvh", **LIGHT_OPTIONS)  # fmt: skip
        v = {
            m: sum(mse(image("many_lights", res, 4, "independent", 600 + s, "direct", opts, light_sampler=m,
                             **LIGHT_OPTIONS), r) for s in range(seeds)) / seeds
            for m in ("uniform", "bvh")
        }  # fmt: skip
        growth.append(v["uniform"] / v["bvh"])
        numbers[f"many_lights_{count}_ratio"] = growth[-1]
    # Splitting in NEE on the most lights: one light sample per vertex against up to SPLIT_LIGHTS of them.
    opts = {"count": counts[-1]}
    r = reference("many_lights", res, ref_spp, cache_dir, integrator="direct", scene_options=opts,
                  light_sampler="bvh", **LIGHT_OPTIONS)  # fmt: skip
    many = {k: timed_variance_over_seeds("many_lights", res, 4, seeds, r, "direct", base_seed=650, scene_options=opts,
                                         light_sampler="bvh", split_lights=k, **LIGHT_OPTIONS)
            for k in (1, SPLIT_LIGHTS)}  # fmt: skip
    split_var = many[1][0] / many[SPLIT_LIGHTS][0]
    split_eff = efficiency_ratio(*many[1], *many[SPLIT_LIGHTS])
    numbers.update({"many_lights_split_variance_ratio": split_var, "many_lights_split_efficiency_ratio": split_eff})
    fig = (
        f"variance {var['uniform']:.4f} -> {var['bvh']:.4f} ({ratio:.2f}x; equal time {eff:.2f}x); "
        f"L3+L4 together {both:.1f}x; "
        "many lights uniform/BVH " + ", ".join(f"{c}: {g:.1f}x" for c, g in zip(counts, growth, strict=True))
        + f"; splitting ({SPLIT_LIGHTS} lights) over one BVH sample: many_lights {counts[-1]} {split_var:.2f}x "
        f"(equal time {split_eff:.2f}x), two-light room {numbers['split_variance_ratio']:.2f}x "
        f"(equal time {numbers['split_efficiency_ratio']:.2f}x)"
    )
    return LessonResult("L4", f"{scene}, 4 spp; many_lights", "variance 0.0306 -> 0.0124 (2.46x); L3+L4 together 7.1x",
                        fig, ratio > 1.0 and min(growth) > 1.0 and split_var > 1.0, numbers, time.perf_counter() - t0,
                        res[0] * res[1] * 3 * seeds * 4 * (3 + 2 * len(counts)) + res[0] * res[1] * seeds * 4 * (
                            3 + SPLIT_LIGHTS) * 3)  # fmt: skip


def lesson_l12(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L12: a small sphere light in the centre of a box vs in a corner (path tracing, 4 spp)."""
    t0 = time.perf_counter()
    res, ref_spp, seeds = light_setup(quick)
    res = (res[0], res[0])
    var, rel = {}, {}
    for where in ("center", "corner"):
        scene = f"box_light_{where}"
        ref = reference(scene, res, ref_spp, cache_dir, integrator="path", max_depth=5, **LIGHT_OPTIONS)
        var[where] = variance_over_seeds(scene, res, 4, seeds, ref, "path", base_seed=700, max_depth=5, **LIGHT_OPTIONS)
        rel[where] = var[where] / float((ref**2).mean())
    ratio = var["corner"] / var["center"]
    rel_ratio = rel["corner"] / rel["center"]
    fig = (f"variance {var['center']:.4f} (centre) -> {var['corner']:.4f} (corner): {ratio:.2f}x; "
           f"relative to the image's mean square {rel_ratio:.2f}x")  # fmt: skip
    return LessonResult("L12", "box_light_center / box_light_corner, 4 spp, max depth 5",
                        "variance 5.91x higher in the corner", fig, rel_ratio > 1.5,
                        {"variance_center": var["center"], "variance_corner": var["corner"], "variance_ratio": ratio,
                         "relative_variance_ratio": rel_ratio},
                        time.perf_counter() - t0, res[0] * res[1] * 10 * seeds * 8)  # fmt: skip


def lesson_l18(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L18: everything at once: independent + area + uniform choice vs Sobol + cone + light BVH (4 spp, direct).

    The talk's ~18x is the product of its three lesson figures, each from its own scene: cone
    sampling 2.90x and the light BVH 2.46x in the two-light room, low discrepancy 2.57x on the bunny
    under the long light (2.90 x 2.46 x 2.57 = 18.3). The same product is computed here from the
    three factors measured one at a time (the room's chain area -> cone -> BVH, and L5's scene at
    16 spp), beside the combined ratio on the room alone, whose low-discrepancy factor is far larger
    (a room lit by two fully visible spheres is mostly smooth integrands; see L5).
    """
    from torchrt.study.patterns import L5_SCENE, ld_variance_ratio

    t0 = time.perf_counter()
    res, ref_spp, seeds = light_setup(quick)
    scene = "two_sphere_lights"
    ref = reference(scene, res, ref_spp, cache_dir, integrator="direct", light_sampler="power", **LIGHT_OPTIONS)
    chain = [("independent", "area", "uniform"), ("independent", "cone", "uniform"), ("independent", "cone", "bvh"),
             ("sobol", "cone", "bvh")]  # fmt: skip
    var = [variance_over_seeds(scene, res, 4, seeds, ref, "direct", sampler=s, light_sampler=ls, sphere_sampling=c,
                               base_seed=800, **LIGHT_OPTIONS) for s, c, ls in chain]  # fmt: skip
    base, best = var[0], var[-1]
    ratio = base / best
    f_cone, f_bvh, f_ld = (var[i] / var[i + 1] for i in range(3))
    # L5's images (same seeds): the factor is L5's 16-spp ratio
    ld_bunny = ld_variance_ratio(L5_SCENE, (res[0], res[0]), 16, seeds, ref_spp, cache_dir, base_seed=200)
    product = f_cone * f_bvh * ld_bunny
    fig = (f"variance {base:.4f} -> {best:.4f} ({ratio:.1f}x: area -> cone {f_cone:.2f}x, uniform -> BVH "
           f"{f_bvh:.2f}x, independent -> Sobol {f_ld:.2f}x); the talk's product of lesson figures "
           f"(cone x BVH x L5's low discrepancy {ld_bunny:.2f}x): {product:.1f}x")  # fmt: skip
    return LessonResult("L18", f"{scene}, 4 spp; {L5_SCENE}, 16 spp", "~18x overall (2.90 x 2.46 x 2.57)", fig,
                        ratio > 3.0 and product > 3.0,
                        {"variance_baseline": base, "variance_all": best, "variance_ratio": ratio,
                         "factor_cone": f_cone, "factor_bvh": f_bvh, "factor_sobol": f_ld,
                         "factor_sobol_bunny": ld_bunny, "product_of_lessons": product},
                        time.perf_counter() - t0, res[0] * res[1] * 3 * seeds * (4 * 4 + 2 * 16))  # fmt: skip
