"""The lessons of the talk as functions that measure themselves (shared/LESSONS.md).

Each ``lesson_*`` renders or samples both sides with the same ray budget, compares against a
converged reference made by torchrt itself (cached on disk as EXR, reproducible from its
seed), and returns a :class:`LessonResult` with the numbers, the seed's figure and whether the
direction agrees. ``run_study`` runs a selection; ``torchrt study`` prints the table.

"Variance" is the image's mean per-pixel squared error against the reference, as in the talk;
"mean error" is the mean absolute per-pixel error.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from torchrt.keys import describe, digest, file_digest
from torchrt.rendering import render
from torchrt.sampling.samplers import Sampler
from torchrt.scene.builtin import SCENES_DIR, load_builtin

__all__ = ["LESSONS", "LessonResult", "format_table", "reference", "run_study"]

DEFAULT_CACHE = Path.home() / ".cache" / "torchrt" / "references"


@dataclass
class LessonResult:
    """One row of the reproduction table."""

    lesson: str
    scene: str
    seed_figure: str
    torchrt_figure: str
    agrees: bool
    numbers: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0
    rays: int = 0
    note: str = ""


def reference(
    scene: str,
    resolution: tuple[int, int],
    spp: int,
    cache_dir: Path | None,
    integrator: str = "ao",
    scene_options: dict[str, object] | None = None,
    **options: object,
) -> torch.Tensor:
    """A converged reference image (1,3,H,W) rendered by torchrt (Sobol, seed 12345), cached as EXR.

    Args:
        scene: a built-in scene name.
        resolution: (width, height).
        spp: reference samples per pixel.
        cache_dir: cache folder (default ``~/.cache/torchrt/references``).
        integrator: ``"ao"`` (default), ``"direct"`` or ``"path"``.
        scene_options: overrides for :func:`~torchrt.scene.builtin.load_builtin` (e.g. ``count``).
        **options: integrator options.
    """
    scene_options = scene_options or {}
    fields = {"scene": scene, "res": resolution, "spp": spp, **{k: str(v) for k, v in options.items()}}
    file = SCENES_DIR / f"{scene}.json"
    if file.is_file():  # an edited scene file must not be served a reference of its old self
        fields["file"] = file_digest(file)
    if integrator != "ao":
        fields |= {"integrator": integrator, **{f"scene.{k}": str(v) for k, v in scene_options.items()}}
    key = describe("study reference", fields)
    name = digest("study reference", fields)
    path = Path(cache_dir or DEFAULT_CACHE) / f"{scene}-{name}.exr"
    if path.is_file():
        from torchrt.io.exr import read_exr

        return read_exr(path)["color"]
    img = render(load_builtin(scene, resolution=resolution, **scene_options), spp=spp, integrator=integrator,
                 sampler="sobol", seed=12345, **options)["color"]  # fmt: skip
    from torchrt.io.exr import write_exr

    write_exr(path, {"color": img}, metadata={"key": key})
    return img


def _ao(scene: str, res: tuple[int, int], spp: int, sampler: str, seed: int, **options: object) -> torch.Tensor:
    return render(load_builtin(scene, resolution=res), spp=spp, integrator="ao", sampler=sampler, seed=seed,
                  **options)["color"]  # fmt: skip


def _img(
    scene: str, res: tuple[int, int], spp: int, sampler: str, seed: int, integrator: str,
    scene_options: dict[str, object] | None = None, **options: object,
) -> torch.Tensor:  # fmt: skip
    return render(load_builtin(scene, resolution=res, **(scene_options or {})), spp=spp, integrator=integrator,
                  sampler=sampler, seed=seed, **options)["color"]  # fmt: skip


def _variance(
    scene: str, res: tuple[int, int], spp: int, seeds: int, ref: torch.Tensor, integrator: str,
    sampler: str = "independent", base_seed: int = 0, **options: object,
) -> float:  # fmt: skip
    """Mean squared error against ``ref`` averaged over ``seeds`` renders."""
    imgs = (_img(scene, res, spp, sampler, base_seed + s, integrator, **options) for s in range(seeds))
    return sum(_mse(i, ref) for i in imgs) / seeds


def _mse(a: torch.Tensor, b: torch.Tensor) -> float:
    return float(((a - b) ** 2).mean())


def _slope(xs: list[float], ys: list[float]) -> float:
    """Least-squares slope of log(y) against log(x)."""
    lx = torch.tensor([math.log(x) for x in xs], dtype=torch.float64)
    ly = torch.tensor([math.log(max(y, 1e-300)) for y in ys], dtype=torch.float64)
    lx = lx - lx.mean()
    return float((lx * (ly - ly.mean())).sum() / (lx * lx).sum())


def _setup(quick: bool) -> tuple[tuple[int, int], int, int]:
    """Resolution, reference spp and number of seeds averaged."""
    return ((32, 32), 256, 2) if quick else ((96, 96), 2048, 4)


def lesson_l1(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L1: uniform vs cosine-weighted hemisphere sampling for AO at 4 spp."""
    t0 = time.perf_counter()
    res, ref_spp, seeds = _setup(quick)
    ref = reference("ao_bunny", res, ref_spp, cache_dir)

    def stats(mode: str, spp: int) -> tuple[float, float]:
        imgs = [_ao("ao_bunny", res, spp, "independent", s, ao_sampling=mode) for s in range(seeds)]
        return (sum(float((i - ref).abs().mean()) for i in imgs) / seeds, sum(_mse(i, ref) for i in imgs) / seeds)

    err_u, var_u = stats("uniform", 4)
    err_c, var_c = stats("cosine", 4)
    equal = None
    for n in range(4, 17):
        if stats("uniform", n)[1] <= var_c:
            equal = n
            break
    ratio = var_u / var_c
    fig = f"error {err_u:.3f} -> {err_c:.3f}; variance {var_u:.4f} -> {var_c:.4f} ({ratio:.2f}x); " + (
        f"{equal} uniform spp ~ 4 cosine spp" if equal else "more than 16 uniform spp ~ 4 cosine spp"
    )
    rays = res[0] * res[1] * 2 * seeds * (8 + sum(range(4, (equal or 16) + 1)))
    seed = "error 0.302 -> 0.229; variance 0.0912 -> 0.0524 (1.74x); 7 uniform spp ~ 4 cosine"
    return LessonResult("L1", "ao_bunny", seed,
                        fig, ratio > 1.0 and err_c < err_u,
                        {"variance_ratio": ratio, "error_uniform": err_u, "error_cosine": err_c,
                         "uniform_spp_equal_to_4_cosine": float(equal or 17)},
                        time.perf_counter() - t0, rays)  # fmt: skip


def lesson_l2(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L2: with independent samples variance falls as 1/N and error as 1/sqrt(N)."""
    t0 = time.perf_counter()
    res, ref_spp, seeds = _setup(quick)
    ref = reference("ao_bunny", res, ref_spp, cache_dir)
    spps = [1, 2, 4, 8] if quick else [1, 2, 4, 8, 16, 32]
    var = [sum(_mse(_ao("ao_bunny", res, n, "independent", 100 + s), ref) for s in range(seeds)) / seeds for n in spps]
    v_slope = _slope(spps, var)
    e_slope = _slope(spps, [math.sqrt(v) for v in var])
    fig = f"variance slope {v_slope:.2f}, RMSE slope {e_slope:.2f} over spp {spps[0]}..{spps[-1]}"
    return LessonResult("L2", "ao_bunny", "2x samples = 1/2 variance (slope -1); 4x samples = 1/2 error (slope -1/2)",
                        fig, -1.3 < v_slope < -0.7 and -0.65 < e_slope < -0.35,
                        {"variance_slope": v_slope, "error_slope": e_slope}, time.perf_counter() - t0,
                        res[0] * res[1] * 2 * seeds * sum(spps))  # fmt: skip


def lesson_l5(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L5: low-discrepancy (Sobol-Owen) vs independent samples at 16 spp: bunny under a skinny triangle light."""
    t0 = time.perf_counter()
    res, ref_spp, seeds = _light_setup(quick)
    res = (res[0], res[0])
    scene = "bunny_skinny_light"
    ref = reference(scene, res, ref_spp, cache_dir, integrator="direct")
    spps = [2, 4, 8, 16]
    out = {name: [_variance(scene, res, n, seeds, ref, "direct", sampler=name, base_seed=200) for n in spps]
           for name in ("independent", "sobol")}  # fmt: skip
    ratio = out["independent"][-1] / out["sobol"][-1]
    slopes = {k: _slope(spps, [math.sqrt(v) for v in vs]) for k, vs in out.items()}
    halve = {k: 2 ** (-1 / v) for k, v in slopes.items()}  # sample-count factor that halves the RMSE
    fig = (f"variance {ratio:.2f}x lower at 16 spp; RMSE slope independent {slopes['independent']:.2f}, "
           f"sobol {slopes['sobol']:.2f} ({halve['sobol']:.1f}x rays to halve the error)")  # fmt: skip
    seed = "variance 2.57x lower; ~2.5x rays to halve error (instead of 4x)"
    return LessonResult("L5", f"{scene}, direct lighting", seed,
                        fig, ratio > 1.2 and slopes["sobol"] < slopes["independent"],
                        {"variance_ratio_16spp": ratio, "error_slope_independent": slopes["independent"],
                         "error_slope_sobol": slopes["sobol"], "rays_to_halve_error_sobol": halve["sobol"]},
                        time.perf_counter() - t0, res[0] * res[1] * 3 * seeds * 2 * sum(spps))  # fmt: skip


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


def lesson_l8(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L8: screen-space blue noise (ZSobol) vs per-pixel scrambled Sobol at equal spp."""
    t0 = time.perf_counter()
    res, ref_spp, seeds = _setup(quick)
    ref = reference("ao_bunny", res, ref_spp, cache_dir)
    hf, err = {}, {}
    for name in ("sobol", "zsobol"):
        imgs = [_ao("ao_bunny", res, 1, name, 300 + s) for s in range(seeds * 2)]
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


#: Reference settings of the light lessons: (resolution, reference spp, seeds) by mode.
def _light_setup(quick: bool) -> tuple[tuple[int, int], int, int]:
    return ((24, 16), 256, 2) if quick else ((128, 96), 4096, 4)


#: Light lessons measure the lighting: emitters seen directly (whose edge pixels are noisy from
#: pixel jitter alone, the same for every light strategy) are hidden, as is common in such studies.
_LIGHT = {"hide_emitters": True}


def lesson_l3(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L3: sphere lights sampled uniformly by area vs by their subtended cone, two-light room, 4 spp (direct)."""
    t0 = time.perf_counter()
    res, ref_spp, seeds = _light_setup(quick)
    scene = "two_sphere_lights"
    ref = reference(scene, res, ref_spp, cache_dir, integrator="direct", light_sampler="power", **_LIGHT)
    var = {m: _variance(scene, res, 4, seeds, ref, "direct", sphere_sampling=m, light_sampler="uniform",
                        base_seed=400, **_LIGHT) for m in ("area", "cone")}  # fmt: skip
    ratio = var["area"] / var["cone"]
    fig = f"variance {var['area']:.4f} -> {var['cone']:.4f} ({ratio:.2f}x)"
    return LessonResult("L3", f"{scene}, 4 spp, uniform light choice", "variance 0.0888 -> 0.0306 (2.90x)", fig,
                        ratio > 1.2, {"variance_area": var["area"], "variance_cone": var["cone"],
                                      "variance_ratio": ratio},
                        time.perf_counter() - t0, res[0] * res[1] * 3 * seeds * 8)  # fmt: skip


def lesson_l4(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L4: uniform vs light-BVH light selection (cone sampling) on the two-light room and on many lights."""
    t0 = time.perf_counter()
    res, ref_spp, seeds = _light_setup(quick)
    scene = "two_sphere_lights"
    ref = reference(scene, res, ref_spp, cache_dir, integrator="direct", light_sampler="power", **_LIGHT)
    var = {m: _variance(scene, res, 4, seeds, ref, "direct", light_sampler=m, base_seed=500, **_LIGHT)
           for m in ("uniform", "bvh")}  # fmt: skip
    var_area = _variance(scene, res, 4, seeds, ref, "direct", light_sampler="uniform", sphere_sampling="area",
                         base_seed=500, **_LIGHT)  # fmt: skip
    ratio = var["uniform"] / var["bvh"]
    both = var_area / var["bvh"]
    numbers = {"variance_uniform": var["uniform"], "variance_bvh": var["bvh"], "variance_ratio": ratio,
               "l3_l4_together": both}  # fmt: skip
    counts = [16, 256] if quick else [16, 256, 4096]
    growth = []
    for count in counts:
        opts = {"count": count}
        r = reference("many_lights", res, ref_spp, cache_dir, integrator="direct", scene_options=opts,
                      light_sampler="bvh", **_LIGHT)  # fmt: skip
        v = {m: sum(_mse(_img("many_lights", res, 4, "independent", 600 + s, "direct", opts, light_sampler=m,
                              **_LIGHT), r) for s in range(seeds)) / seeds for m in ("uniform", "bvh")}  # fmt: skip
        growth.append(v["uniform"] / v["bvh"])
        numbers[f"many_lights_{count}_ratio"] = growth[-1]
    fig = (
        f"variance {var['uniform']:.4f} -> {var['bvh']:.4f} ({ratio:.2f}x); L3+L4 together {both:.1f}x; "
        "many lights uniform/BVH " + ", ".join(f"{c}: {g:.1f}x" for c, g in zip(counts, growth, strict=True))
    )
    return LessonResult("L4", f"{scene}, 4 spp; many_lights", "variance 0.0306 -> 0.0124 (2.46x); L3+L4 together 7.1x",
                        fig, ratio > 1.0 and min(growth) > 1.0, numbers, time.perf_counter() - t0,
                        res[0] * res[1] * 3 * seeds * 4 * (3 + 2 * len(counts)))  # fmt: skip


def lesson_l12(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L12: a small sphere light in the centre of a box vs in a corner (path tracing, 4 spp)."""
    t0 = time.perf_counter()
    res, ref_spp, seeds = _light_setup(quick)
    res = (res[0], res[0])
    var, rel = {}, {}
    for where in ("center", "corner"):
        scene = f"box_light_{where}"
        ref = reference(scene, res, ref_spp, cache_dir, integrator="path", max_depth=5, **_LIGHT)
        var[where] = _variance(scene, res, 4, seeds, ref, "path", base_seed=700, max_depth=5, **_LIGHT)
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
    """L18: everything at once: independent + area + uniform choice vs Sobol + cone + light BVH (4 spp, direct)."""
    t0 = time.perf_counter()
    res, ref_spp, seeds = _light_setup(quick)
    scene = "two_sphere_lights"
    ref = reference(scene, res, ref_spp, cache_dir, integrator="direct", light_sampler="power", **_LIGHT)
    base = _variance(scene, res, 4, seeds, ref, "direct", sampler="independent", light_sampler="uniform",
                     sphere_sampling="area", base_seed=800, **_LIGHT)  # fmt: skip
    best = _variance(scene, res, 4, seeds, ref, "direct", sampler="sobol", light_sampler="bvh",
                     sphere_sampling="cone", base_seed=800, **_LIGHT)  # fmt: skip
    ratio = base / best
    fig = f"variance {base:.4f} -> {best:.4f} ({ratio:.1f}x)"
    return LessonResult("L18", f"{scene}, 4 spp", "~18x overall", fig, ratio > 3.0,
                        {"variance_baseline": base, "variance_all": best, "variance_ratio": ratio},
                        time.perf_counter() - t0, res[0] * res[1] * 3 * seeds * 8)  # fmt: skip


def _render_full(scene: str, res: tuple[int, int], spp: int, seed: int, **kw: object):
    return render(load_builtin(scene, resolution=res), spp=spp, seed=seed, **kw)


def _rel_mse(img: torch.Tensor, ref: torch.Tensor) -> float:
    """Squared error after Reinhard tone mapping ``x / (1 + x)`` (what adaptive sampling targets), relative."""
    t_img, t_ref = img / (1 + img), ref / (1 + ref)
    return float(((t_img - t_ref) ** 2 / (t_ref**2 + 1e-2)).mean())


def lesson_l9(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L9: the per-pixel variance estimate at 4 spp (glossy bunny under the sky) against the true error."""
    from torchrt.film.pooled import correlation

    t0 = time.perf_counter()
    res, ref_spp, seeds = _light_setup(quick)
    res = (res[0], res[0])
    scene = "glossy_envmap"
    ref = reference(scene, res, ref_spp, cache_dir, integrator="path", max_depth=4)
    out = _render_full(scene, res, 4, 900, integrator="path", max_depth=4)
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
    res, ref_spp, seeds = _light_setup(quick)
    res = (res[0], res[0])
    scene, kw = "glossy_envmap", {"integrator": "path", "max_depth": 4}
    ref = reference(scene, res, ref_spp, cache_dir, **kw)
    spp = 16

    def error(s: int, adaptive: AdaptiveOptions | None) -> float:
        return _rel_mse(_render_full(scene, res, spp, 1000 + s, adaptive=adaptive, **kw)["color"], ref)

    uni = sum(error(s, None) for s in range(seeds)) / seeds
    ada = sum(error(s, AdaptiveOptions(mode="budget", min_spp=4, passes=3)) for s in range(seeds)) / seeds
    pool = sum(error(s, AdaptiveOptions(mode="budget", min_spp=4, passes=3, pooled=True)) for s in range(seeds)) / seeds
    # At 4 samples a pixel that has not found the glossy highlight looks converged: start at 8 and
    # decide on the pooled variance (lesson L11), or quality mode stops too early where it matters.
    quality = AdaptiveOptions(mode="quality", target=1e-3, min_spp=8, max_spp=256, step=4, pooled=True)
    q = _render_full(scene, res, spp, 1100, adaptive=quality, **kw)
    q_err, q_spp = _rel_mse(q["color"], ref), float(q["spp"].mean())
    equal_uniform = spp * uni / max(q_err, 1e-30)  # uniform spp with the same relMSE (error ~ 1/spp)
    ratio, ratio_pool = uni / ada, uni / pool
    fig = (f"tone-mapped relMSE at 16 spp: uniform {uni:.5f}, budget-adaptive {ada:.5f} ({ratio:.2f}x; on pooled "
           f"variance {ratio_pool:.2f}x); quality-driven: {q_spp:.1f} spp on average for {q_err:.5f}, uniform needs "
           f"about {equal_uniform:.0f} spp ({1 - q_spp / equal_uniform:.0%} saved)")  # fmt: skip
    return LessonResult("L10", f"{scene}, path, max depth 4", "more samples where error is high", fig,
                        ratio > 1.0 and q_spp < equal_uniform,
                        {"error_ratio": ratio, "error_ratio_pooled": ratio_pool, "quality_spp": q_spp,
                         "uniform_spp_equal": equal_uniform},
                        time.perf_counter() - t0, res[0] * res[1] * 5 * (3 * seeds * spp + int(q_spp)))  # fmt: skip


def lesson_l11(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L11: pooled (feature-weighted neighbourhood) vs per-pixel variance, as predictors of the expected error.

    The expected squared error of a pixel is estimated, for each render, from the other renders
    (leave one out), so that neither estimate is scored against its own noise.
    """
    from torchrt.film.pooled import correlation, pooled_variance

    t0 = time.perf_counter()
    res, ref_spp, seeds = _light_setup(quick)
    res = (res[0], res[0])
    scene = "glossy_envmap"
    ref = reference(scene, res, ref_spp, cache_dir, integrator="path", max_depth=4)
    renders = 4 * seeds
    est_px, est_pool, err = [], [], []
    for s in range(renders):
        out = _render_full(scene, res, 4, 1200 + s, integrator="path", max_depth=4)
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


#: Firefly lessons hide the light and its mirror images (seen through delta bounces from the camera),
#: whose edge pixels are noisy from pixel jitter alone: what is left are caustics and lit surfaces.
_FIREFLY = {"hide_emitters": "specular"}


def _firefly_setup(quick: bool, cache_dir: Path | None) -> tuple[str, tuple[int, int], torch.Tensor, int]:
    res, ref_spp, seeds = _light_setup(quick)
    res = (48, 48) if quick else (res[0], res[0])  # fireflies are rare: enough pixels to see them
    scene = "mirror_sphere_small_light"  # a small bright light: its caustic through the mirror makes fireflies
    ref = reference(scene, res, ref_spp * 4, cache_dir, integrator="path", max_depth=6, **_FIREFLY)
    return scene, res, ref, seeds


def lesson_l14(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L14: fireflies on the mirror-sphere scene at 16 and 64 spp; clamping each sample at 3."""
    t0 = time.perf_counter()
    scene, res, ref, seeds = _firefly_setup(quick, cache_dir)
    kw = {"integrator": "path", "max_depth": 6, **_FIREFLY}
    fire, var, var_c, energy = {}, 0.0, 0.0, 0.0
    for spp in (16, 64):
        img = _render_full(scene, res, spp, 1400, **kw)["color"]
        fire[spp] = int((img.mean(1) - ref.mean(1) > 1.0).sum())  # a speck brighter than the answer by 1
    for s in range(seeds):
        plain = _render_full(scene, res, 16, 1500 + s, **kw)["color"]
        clamped = _render_full(scene, res, 16, 1500 + s, clamp=3.0, clamp_indirect_only=True, **kw)["color"]
        var += _mse(plain, ref) / seeds
        var_c += _mse(clamped, ref) / seeds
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
    scene, res, ref, seeds = _firefly_setup(quick, cache_dir)
    kw = {"integrator": "path", "max_depth": 6, **_FIREFLY}
    methods = ("decoro", "zirr")
    var, err, energy = 0.0, dict.fromkeys(methods, 0.0), dict.fromkeys(methods, 0.0)
    for s in range(seeds):
        plain = _render_full(scene, res, 16, 1500 + s, **kw)["color"]
        var += _mse(plain, ref) / seeds
        for m in methods:
            img = _render_full(scene, res, 16, 1500 + s, outliers=m, **kw)["color"]
            err[m] += _mse(img, ref) / seeds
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
    scene, res, ref, seeds = _firefly_setup(quick, cache_dir)
    kw = {"integrator": "path", "max_depth": 6, **_FIREFLY}
    var, var_r, energy = 0.0, 0.0, 0.0
    for s in range(seeds):
        plain = _render_full(scene, res, 16, 1600 + s, **kw)["color"]
        reg = _render_full(scene, res, 16, 1600 + s, regularize=0.5, **kw)["color"]
        var += _mse(plain, ref) / seeds
        var_r += _mse(reg, ref) / seeds
        energy += float(reg.mean() / ref.mean()) / seeds
    ratio = var / var_r
    fig = f"variance {var:.4f} -> {var_r:.4f} ({ratio:.1f}x); mean {energy:.2f}x the reference (bias)"
    return LessonResult("L16", f"{scene}, 16 spp, roughness 0.5 x spp^-1/4", "9.8x less variance, no darkening",
                        fig, ratio > 1.2, {"variance_ratio": ratio, "mean_ratio": energy},
                        time.perf_counter() - t0, res[0] * res[1] * 12 * 32 * seeds)  # fmt: skip


LESSONS: dict[str, Callable[..., LessonResult]] = {
    "L1": lesson_l1, "L2": lesson_l2, "L3": lesson_l3, "L4": lesson_l4, "L5": lesson_l5, "L6": lesson_l6,
    "L7": lesson_l7, "L8": lesson_l8, "L9": lesson_l9, "L10": lesson_l10, "L11": lesson_l11, "L12": lesson_l12,
    "L13": lesson_l13, "L14": lesson_l14, "L15": lesson_l15, "L16": lesson_l16, "L18": lesson_l18,
}  # fmt: skip

#: Entry-point group of lessons that live in other packages (``denoise`` provides L17, the hybrid
#: pipeline): torchrt never imports ``denoise``; the study finds it through its package metadata.
PLUGIN_GROUP = "torchrt.lessons"


def all_lessons() -> dict[str, Callable[..., LessonResult]]:
    """:data:`LESSONS` plus the lessons installed packages register under :data:`PLUGIN_GROUP`, in lesson order."""
    from importlib.metadata import entry_points

    found = dict(LESSONS)
    for ep in entry_points(group=PLUGIN_GROUP):
        try:
            found[ep.name] = ep.load()
        except ImportError as exc:  # an optional package missing its dependencies: leave its lesson out
            warnings.warn(f"lesson {ep.name} ({ep.value}) is not available: {exc}", stacklevel=2)
    return dict(sorted(found.items(), key=lambda kv: int(kv[0][1:])))


def run_study(
    lessons: list[str] | None = None,
    quick: bool = False,
    cache_dir: Path | None = None,
    progress: bool = False,
    out_dir: Path | None = None,
) -> list[LessonResult]:
    """Run the selected lessons (default: all of :func:`all_lessons`).

    Raises:
        ValueError: an unknown lesson id (the message lists the available ones).
    """
    available = all_lessons()
    names = lessons or list(available)
    unknown = [n for n in names if n not in available]
    if unknown:
        raise ValueError(f"unknown lesson {unknown[0]!r}; available: {', '.join(available)}")
    results = []
    for name in names:
        if progress:
            print(f"running {name} ...", flush=True)
        kwargs = {"out_dir": out_dir} if name == "L7" else {}
        results.append(available[name](quick=quick, cache_dir=cache_dir, **kwargs))
    return results


def format_table(results: list[LessonResult]) -> str:
    """The reproduction table in markdown."""
    rows = [
        "| lesson | scene | seed figure | torchrt figure | direction agrees | time s |",
        "|---|---|---|---|---|---:|",
    ]
    for r in results:
        note = f" ({r.note})" if r.note else ""
        rows.append(f"| {r.lesson} | {r.scene} | {r.seed_figure} | {r.torchrt_figure}{note} | "
                    f"{'yes' if r.agrees else 'NO'} | {r.seconds:.1f} |")  # fmt: skip
    return "\n".join(rows)


def to_json(results: list[LessonResult]) -> str:
    """The results as JSON."""
    return json.dumps([asdict(r) for r in results], indent=1)
