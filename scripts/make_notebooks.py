"""Write the notebooks in notebooks/ from the cells below (they call the public API only).

Run `python scripts/make_notebooks.py` after editing, then `make notebooks-html` for the executed
copies in docs/notebooks/. The notebooks run in quick mode (small images) unless the environment
says TORCHRT_QUICK=0; the test suite executes every notebook with TORCHRT_QUICK=1 set explicitly,
so they cannot rot.
"""

from pathlib import Path

import nbformat as nbf

HEAD = """import os
from pathlib import Path

import matplotlib.pyplot as plt
import torch

import torchrt
from torchrt.rendering import render
from torchrt.scene.builtin import load_builtin

# Quick mode (small images, short references) unless the environment says TORCHRT_QUICK=0.
QUICK = os.environ.get("TORCHRT_QUICK", "1") != "0"
CACHE = Path(os.environ.get("TORCHRT_CACHE", Path.home() / ".cache" / "torchrt" / "references"))
RES = (32, 32) if QUICK else (128, 128)
plt.rcParams["figure.dpi"] = 72  # modest figures: the executed copies in docs/notebooks stay small
print("quick mode" if QUICK else "full mode", "- references cached in", CACHE)"""


def intro(title: str, stem: str) -> str:
    """The first markdown cell: the title and summary, then how the notebook runs and where its executed copy is."""
    return (
        f"{title}\n\n"
        "**Quick mode is the default**: small images and short references, so every cell finishes in "
        "seconds on a laptop CPU. For the full-size figures start Jupyter with `TORCHRT_QUICK=0` "
        "(for example `TORCHRT_QUICK=0 jupyter lab`). Converged references are rendered once and "
        "cached in `TORCHRT_CACHE` (default `~/.cache/torchrt/references`). An executed copy of this "
        f"notebook, outputs included, is [docs/notebooks/{stem}.html](../docs/notebooks/{stem}.html)."
    )


TABLE_MD = (
    "The lesson functions of `torchrt.study` measure the same claims with fixed seeds and more renders; "
    "each row gives the talk's figure (*seed figure*), torchrt's, and whether the direction of the "
    "effect agrees. The digits depend on the scene; the direction and the order of magnitude are what "
    "must match (docs/lessons.md)."
)

NB1 = [
    (
        "md",
        intro(
            "# Monte Carlo basics and ambient occlusion (lessons L1, L2, L13)\n\nAmbient occlusion of the "
            "bunny with uniform and cosine-weighted hemisphere sampling at the same ray budget, against a "
            "converged torchrt reference; how the variance falls with the sample count; and why one rare "
            "sample can dominate an estimate.",
            "01_monte_carlo_and_ao",
        ),
    ),
    ("code", HEAD),
    (
        "md",
        """## L1: sample where the integrand is large

A pixel's ambient occlusion is the cosine-weighted fraction of the hemisphere above its surface
point that is open. Monte Carlo estimates the integral as the average of `f(x) / p(x)` over
directions `x` drawn with density `p`. Uniform sampling (`p = 1 / 2pi`) spends many rays at grazing
angles, where the cosine makes them count for little; cosine-weighted sampling (`p = cos / pi`)
makes `f / p` the same for every open direction, so only the occluders add variance. Both are
unbiased and trace the same rays per pixel; the talk measured 1.74x lower variance at 4 spp.""",
    ),
    (
        "code",
        """from torchrt.study import reference

ref = reference("ao_bunny", RES, 256 if QUICK else 2048, CACHE)
scene = load_builtin("ao_bunny", resolution=RES)
imgs = {k: render(scene, spp=4, integrator="ao", ao_sampling=k, seed=1)["color"] for k in ("uniform", "cosine")}
fig, ax = plt.subplots(1, 3, figsize=(12, 4))
for a, (title, img) in zip(ax, [("reference", ref), *imgs.items()]):
    a.imshow(img[0].permute(1, 2, 0).clamp(0, 1)); a.set_title(title); a.axis("off")
mse = {k: float(((v - ref) ** 2).mean()) for k, v in imgs.items()}
print(f"variance uniform / cosine at 4 spp: {mse['uniform'] / mse['cosine']:.2f}x")
mse""",
    ),
    (
        "md",
        """## L2: variance against the sample count (independent samples)

The average of `N` independent samples has variance `sigma^2 / N`: the variance halves when the
rays double, and the error (its square root) only halves when they quadruple. On a log-log plot the
measured variance follows the dashed `1/N` line with slope -1; the low-discrepancy samplers of
notebook 02 (lesson L5) do better than this.""",
    ),
    (
        "code",
        """from torchrt.study.core import loglog_slope

spps = [1, 2, 4, 8] if QUICK else [1, 2, 4, 8, 16, 32]
var = [float(((render(scene, spp=n, integrator="ao", seed=7)["color"] - ref) ** 2).mean()) for n in spps]
plt.figure(figsize=(4, 3)); plt.loglog(spps, var, "o-", label="measured")
plt.loglog(spps, [var[0] / n for n in spps], "--", label="1/N"); plt.xlabel("spp"); plt.ylabel("variance"); plt.legend()
print(f"log-log slope {loglog_slope(spps, var):.2f} (1/N is -1)")""",
    ),
    (
        "md",
        """## L13: one rare large sample dominates an estimate

Take `f(x) = 1` for `x < 0.999` and `100` otherwise: its integral is 1.099. Six samples that happen
to be `(1, 1, 1, 1, 1, 100)` estimate 17.5; six more ones bring it to 9.25. The estimator is
unbiased, yet almost every 6-sample estimate is 1 and a few are enormous: the variance lives in
rare samples the pixel's own statistics have not seen. On screen those samples are fireflies
(notebook 04, lessons L9 and L14-L16). The L13 row of the table below checks the arithmetic and
a million-sample estimate.""",
    ),
    ("md", "## The lesson table\n\n" + TABLE_MD),
    (
        "code",
        """from torchrt.study import format_table, run_study
from IPython.display import Markdown

Markdown(format_table(run_study(["L1", "L2", "L13"], quick=QUICK, cache_dir=CACHE)))""",
    ),
]

NB2 = [
    (
        "md",
        intro(
            "# Sample patterns (lessons L5, L6, L7, L8)\n\nPoint sets of every sampler, the elementary intervals "
            "of 32 Sobol and pmj02 points, the screen-space error spectrum of ZSobol (blue noise) "
            "against per-pixel scrambled Sobol, and low discrepancy in an image (L5).",
            "02_sample_patterns",
        ),
    ),
    ("code", HEAD),
    (
        "md",
        """## L7: what matters in a pattern

Three properties: **low discrepancy** (every box of the square holds about its share of the
points; the L2-star discrepancy in each title measures it, lower is better), **blue noise** (no
two points close together: no clumps and no large holes), and **good prefixes** (the first 64 of
the 256 points, in red, are already well spread, so a render that stops early, as adaptive sampling
does, still has a good pattern). Independent points clump; stratified points cover the square but
their prefixes do not; Halton, Sobol and pmj02 have all three. ZSobol's points are Sobol points
spread over the pixels of an image (see L8), so one pixel's points are a subset of a larger set.""",
    ),
    (
        "code",
        """from torchrt.sampling.samplers import SAMPLER_TYPES, Sampler
from torchrt.study import l2_star_discrepancy

pix = torch.tensor([0])
fig, ax = plt.subplots(1, len(SAMPLER_TYPES), figsize=(3 * len(SAMPLER_TYPES), 3))
for a, name in zip(ax, SAMPLER_TYPES):
    s = Sampler(name, spp=256, seed=2, width=16, height=16)
    pts = torch.cat([s.get_2d(pix, i, 0) for i in range(256)])
    a.scatter(pts[:64, 0], pts[:64, 1], s=4, c="red"); a.scatter(pts[64:, 0], pts[64:, 1], s=2, c="gray")
    a.set_title(f"{name}\\nL2* {l2_star_discrepancy(pts):.4f}")
    a.set_aspect("equal"); a.set_xticks([]); a.set_yticks([])""",
    ),
    (
        "md",
        """## L6: 32 points, every elementary interval 2^a x 2^(5-a) holds one point

Cut the unit square into 32 equal boxes, as 1x32, 2x16, 4x8, 8x4, 16x2 or 32x1 cells: the first 32
points of a (0,2)-sequence put exactly one point into every cell of every one of these six cuts, and
so does every aligned block of 2^k points for its own cuts. Sobol (Owen-scrambled) and pmj02 both
have the property; `is_net` checks each cut, and independent points fail it.""",
    ),
    (
        "code",
        """from torchrt.study import is_net

fig, ax = plt.subplots(2, 6, figsize=(14, 5))
nets = {}
for row, name in zip(ax, ("sobol", "pmj02")):
    s = Sampler(name, spp=32, seed=1)
    pts = torch.cat([s.get_2d(pix, i, 0) for i in range(32)]).double()
    nets[name] = is_net(pts, 5)
    for a, k in zip(row, range(6)):
        nx, ny = 2**k, 2 ** (5 - k)
        for i in range(1, nx): a.axvline(i / nx, lw=0.5, c="gray")
        for j in range(1, ny): a.axhline(j / ny, lw=0.5, c="gray")
        a.scatter(pts[:, 0], pts[:, 1], s=6); a.set_title(f"{name} {nx}x{ny}"); a.set_xticks([]); a.set_yticks([])
s = Sampler("independent", spp=32, seed=1)
nets["independent"] = is_net(torch.cat([s.get_2d(pix, i, 0) for i in range(32)]).double(), 5)
nets""",
    ),
    (
        "md",
        """## L8: blue-noise dithering moves the error to high frequencies

At 1 spp each pixel's error is one random draw. Per-pixel scrambled Sobol draws these independently
for every pixel, so the error image is white noise: the same power at every spatial frequency,
low-frequency blotches included, and the eye sees blotches. ZSobol (Ahmed and Wonka 2020, pbrt-v4's
`ZSobolSampler`) walks the pixels along a Morton (Z) curve and gives neighbouring pixels
consecutive, well-separated points of one Sobol sequence, so neighbours' errors are
anti-correlated: the same error magnitude, its power pushed to high frequencies, where a small blur,
the eye or a denoiser removes it.

First the sample values themselves: the first value of every pixel of a 64x64 image, and the
power spectrum of those images (`torchrt.study.power_spectrum`, zero frequency in the centre) with
its radial average (`radial_power_spectrum`, cycles per pixel; 0.5 is the Nyquist frequency).
Uniform values have variance 1/12, so white noise sits flat at 0.083; ZSobol's spectrum has a dark
hole around the centre, the signature of blue noise.""",
    ),
    (
        "code",
        """from torchrt.study import high_frequency_fraction, power_spectrum, radial_power_spectrum

values = {name: [Sampler(name, spp=1, seed=s, width=64, height=64).get_1d(torch.arange(64 * 64), 0, 0).reshape(64, 64)
                 for s in range(4)] for name in ("sobol", "zsobol")}
fig, ax = plt.subplots(1, 5, figsize=(17, 3.4))
for i, (name, v) in enumerate(values.items()):
    ax[i].imshow(v[0][:32, :32], cmap="gray", interpolation="nearest"); ax[i].set_title(f"{name}: values (32x32 crop)")
    spectrum = (sum(power_spectrum(x) for x in v) / len(v)).clamp(min=1e-4).log10()
    ax[2 + i].imshow(spectrum, cmap="magma", vmin=-3, vmax=-0.5, interpolation="nearest")
    ax[2 + i].set_title(f"{name}: log10 power (centre 0)")
    f, p = radial_power_spectrum(v, bins=16)
    ax[4].plot(f, p, "o-", label=name)
ax[4].axhline(1 / 12, ls="--", c="gray", lw=0.8); ax[4].set_xlabel("cycles per pixel"); ax[4].set_ylabel("power")
ax[4].set_title("radially averaged spectrum"); ax[4].legend()
for a in ax[:4]: a.set_xticks([]); a.set_yticks([])
fig.tight_layout()""",
    ),
    (
        "md",
        """Then the error of a render: ambient occlusion of the bunny at 1 spp, the error against the
reference per pixel (red too bright, blue too dark) and the radially averaged power spectrum of the
error, averaged over several seeds. The mean absolute error is about the same; ZSobol's spectrum
rises with the frequency and its share of energy above half the Nyquist frequency
(`high_frequency_fraction`, the L8 row's measure) is higher. The images are small in quick mode,
so the curves are coarse; `TORCHRT_QUICK=0` renders 128x128.""",
    ),
    (
        "code",
        """from torchrt.study import reference

ref = reference("ao_bunny", RES, 256 if QUICK else 2048, CACHE)
scene = load_builtin("ao_bunny", resolution=RES)
seeds = range(8 if QUICK else 16)
errs = {name: [(render(scene, spp=1, integrator="ao", sampler=name, seed=300 + s)["color"] - ref)[0, 0] for s in seeds]
        for name in ("sobol", "zsobol")}
lim = float(errs["sobol"][0].abs().quantile(0.99))
fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
for i, name in enumerate(errs):
    ax[i].imshow(errs[name][0], cmap="RdBu", vmin=-lim, vmax=lim); ax[i].set_title(f"{name}: 1-spp error")
    ax[i].set_xticks([]); ax[i].set_yticks([])
    f, p = radial_power_spectrum(errs[name], bins=8 if QUICK else 16)
    ax[2].plot(f, p, "o-", label=name)
ax[2].set_xlabel("cycles per pixel"); ax[2].set_ylabel("power"); ax[2].set_title(f"radial average, {len(seeds)} seeds")
ax[2].legend()
fig.tight_layout()
{name: {"mean |error|": round(sum(float(x.abs().mean()) for x in e) / len(e), 4),
        "energy above half Nyquist": round(sum(high_frequency_fraction(x) for x in e) / len(e), 3)}
 for name, e in errs.items()}""",
    ),
    (
        "md",
        """## L5: low-discrepancy sample values in an image, and why the gain depends on the scene

The talk's L5 scene: the bunny lit from above and in front by a long skinny triangle light
(`bunny_long_light`), 16 samples per pixel, independent against Sobol (Owen-scrambled). Most of the
bunny is partly shadowed by itself, and there a pixel's integral over the light is discontinuous:
Owen-scrambled points converge as about `N^-1.5` in variance there, against `N^-3` where the
integrand is smooth (Owen 1997). Lit from behind by a short light (`bunny_skinny_light`), little of
the image is in penumbra, and the same samplers differ several times more.""",
    ),
    (
        "code",
        """RES5 = (32, 32) if QUICK else (160, 160)
fig, ax = plt.subplots(2, 2, figsize=(8, 8))
gain = {}
for row, name in zip(ax, ("bunny_long_light", "bunny_skinny_light")):
    sc = load_builtin(name, resolution=RES5)
    imgs = {s: torch.stack([render(sc, spp=16, sampler=s, seed=20 + i, integrator="direct")["color"][0]
                            for i in range(3)]) for s in ("independent", "sobol")}
    var = {s: float(v.var(0).mean()) for s, v in imgs.items()}
    gain[name] = var["independent"] / var["sobol"]
    for col, s in enumerate(("independent", "sobol")):
        row[col].imshow(imgs[s][0].permute(1, 2, 0).clamp(0, 1) ** (1 / 2.2))
        row[col].set_title(f"{name}: {s}, 16 spp")
for a in ax.flat: a.set_xticks([]); a.set_yticks([])
{k: f"{v:.1f}x less variance with Sobol" for k, v in gain.items()}""",
    ),
    ("md", "## The study rows: L6, L7 (discrepancy) and L8 (the error spectrum)\n\n" + TABLE_MD),
    (
        "code",
        """from torchrt.study import format_table, run_study
from IPython.display import Markdown

Markdown(format_table(run_study(["L6", "L7", "L8"], quick=QUICK, cache_dir=CACHE, out_dir=CACHE / "patterns")))""",
    ),
]


NB3 = [
    (
        "md",
        intro(
            "# Choosing rays wisely: lights (lessons L3, L4, L12, L18)\n\nDirect lighting of a room lit by "
            "two sphere lights at 4 spp: sphere lights sampled by area or by their subtended cone (L3), the "
            "light chosen uniformly or with the light BVH (L4), and everything together (L18); then a small "
            "light moved into a corner, where path tracing stops being robust (L12). Emitters seen directly "
            "are hidden so that the images show the lighting only.",
            "03_light_sampling",
        ),
    ),
    ("code", HEAD),
    (
        "md",
        """## L3, L4, L18: sample the light that matters, where it matters

**L3**: a point sampled uniformly on a sphere light's area is on the far side half the time, and
that sample carries nothing; sampling the cone of directions the sphere subtends from the shading
point only produces directions that hit it (the talk: 2.90x lower variance). **L4**: with several
lights, choosing one uniformly wastes samples on lights that are far away or behind the surface;
the light BVH (`torchrt.lights.light_bvh`) chooses by an importance bound of each cluster of
lights, its power, distance and orientation (2.46x). **L18**: the improvements multiply with the
low-discrepancy samples of notebook 02 (the talk: about 18x). Every image traces the same rays; the
second row is the squared error against the reference.""",
    ),
    (
        "code",
        """from torchrt.study import reference

RES = (24, 16) if QUICK else (256, 192)
scene = load_builtin("two_sphere_lights", resolution=RES)
ref = reference("two_sphere_lights", RES, 64 if QUICK else 4096, CACHE, integrator="direct",
                light_sampler="power", hide_emitters=True)
configs = {
    "area + uniform": dict(sphere_sampling="area", light_sampler="uniform"),
    "cone + uniform (L3)": dict(sphere_sampling="cone", light_sampler="uniform"),
    "cone + BVH (L4)": dict(sphere_sampling="cone", light_sampler="bvh"),
    "Sobol + cone + BVH (L18)": dict(sphere_sampling="cone", light_sampler="bvh", sampler="sobol"),
}
fig, ax = plt.subplots(2, len(configs) + 1, figsize=(4 * (len(configs) + 1), 7))
ax[0, 0].imshow(ref[0].permute(1, 2, 0).clamp(0, 1) ** (1 / 2.2)); ax[0, 0].set_title("reference")
ax[1, 0].axis("off")
for i, (name, opts) in enumerate(configs.items(), start=1):
    img = render(scene, spp=4, integrator="direct", hide_emitters=True, seed=1, **opts)["color"]
    err = (img - ref).pow(2).mean(1)[0]
    ax[0, i].imshow(img[0].permute(1, 2, 0).clamp(0, 1) ** (1 / 2.2)); ax[0, i].set_title(name)
    ax[1, i].imshow(err, cmap="magma", vmax=float(err.quantile(0.99)))
    ax[1, i].set_title(f"MSE {float(err.mean()):.4f}")
for a in ax.flat: a.set_xticks([]); a.set_yticks([])""",
    ),
    (
        "md",
        """## Light selection with many lights: exact variance of one light sample per shading point

The gain of L4 grows with the number of lights. For points on the floor of a scene with many small
lights, `point_contributions` gives each light's unoccluded contribution and `selection_variance`
the exact variance of choosing one light with a given probability mass function: uniform against
the light BVH's. The ratio climbs with the light count, because a uniform choice almost always picks
a light too far away to matter.""",
    ),
    (
        "code",
        """from torchrt.lights.lightset import LightSet
from torchrt.lights.light_bvh import LightBVH, point_contributions, selection_variance

counts = [10, 100, 1000] if QUICK else [10, 100, 1000, 10000, 100000]
ratios = []
for count in counts:
    lights = LightSet(load_builtin("many_lights", count=count, resolution=(8, 8)), light_sampler="bvh")
    bounds = lights.bounds()
    g = torch.Generator().manual_seed(0)
    p = (torch.rand(256, 3, generator=g) - 0.5) * torch.tensor([8.0, 0.0, 8.0])  # points on the floor
    n = torch.tensor([[0.0, 1.0, 0.0]]).expand(256, 3)
    c = point_contributions(bounds, p, n)
    pmf_u = torch.full((256, lights.count), 1.0 / lights.count)
    pmf_b = LightBVH.build(bounds).pmf_all(p, n)
    ratios.append(float(selection_variance(c, pmf_u).mean() / selection_variance(c, pmf_b).mean()))
plt.figure(figsize=(5, 3.5)); plt.loglog(counts, ratios, "o-")
plt.xlabel("lights"); plt.ylabel("variance uniform / BVH")
plt.grid(True, which="both", alpha=0.3); ratios""",
    ),
    (
        "md",
        """## Beyond the talk: splitting in next-event estimation

One light sample per vertex leaves the variance of choosing *which* light. The light BVH's adaptive
splitting (Conty Estevez and Kulla 2018) instead walks down from the root and splits every node
whose lights would be a poor single choice from this point (their spread of distance and power is
large), until `split_lights` nodes are held; one light is then drawn below each, each with its own
shadow ray, MIS-weighted with the light's probability within its node. `split_lights=8` on many
lights: the same 4 spp, several shadow rays per vertex, much less noise.
`benchmarks/bench_nee_splitting.py` measures it at equal time.""",
    ),
    (
        "code",
        """RES_S = (32, 24) if QUICK else (192, 144)
many = load_builtin("many_lights", count=256, resolution=RES_S)
kws = dict(spp=4, integrator="direct", light_sampler="bvh", hide_emitters=True, sampler="independent")
fig, ax = plt.subplots(2, 2, figsize=(9, 6.5))
split_var = {}
for col, k in enumerate((1, 8)):
    out = render(many, seed=3, split_lights=k, **kws)
    split_var[k] = float(out["variance"].mean())
    ax[0, col].imshow(out["color"][0].permute(1, 2, 0).clamp(0, 1) ** (1 / 2.2))
    ax[0, col].set_title(f"split_lights={k}")
    ax[1, col].imshow(out["variance"][0].mean(0), cmap="magma", vmax=float(out["variance"].quantile(0.99)))
    ax[1, col].set_title(f"per-pixel variance, mean {split_var[k]:.4f}")
for a in ax.flat: a.set_xticks([]); a.set_yticks([])
print(f"variance, one light / eight: {split_var[1] / split_var[8]:.1f}x")""",
    ),
    (
        "md",
        """## L12: path tracing is not robust

The same box twice, lit by the same small sphere light: once in the middle of the room, once pushed
into a corner. In the corner the light floods the walls beside it, and the rest of the room is lit
mostly by light bounced off that small, bright patch: light sampling at each hit finds the light
but not the patch, which only a lucky BSDF sample reaches. The paths that carry most of the light
are rare, and the image at the same 4 spp is far noisier (the talk: 5.91x). Variance is shown
relative to the image's mean square, since the two rooms differ in brightness.""",
    ),
    (
        "code",
        """RES12 = (24, 24) if QUICK else (128, 128)
kw12 = dict(integrator="path", max_depth=5, hide_emitters=True)
fig, ax = plt.subplots(2, 3, figsize=(10, 7))
rel = {}
for row, where in zip(ax, ("center", "corner")):
    name = f"box_light_{where}"
    ref12 = reference(name, RES12, 256 if QUICK else 1024, CACHE, **kw12)
    img = render(load_builtin(name, resolution=RES12), spp=4, seed=700, **kw12)["color"]
    err = (img - ref12).pow(2).mean(1)[0]
    rel[where] = float(err.mean() / ref12.pow(2).mean())
    row[0].imshow(ref12[0].permute(1, 2, 0).clamp(0, 1) ** (1 / 2.2)); row[0].set_title(f"{where}: reference")
    row[1].imshow(img[0].permute(1, 2, 0).clamp(0, 1) ** (1 / 2.2)); row[1].set_title(f"{where}: 4 spp")
    row[2].imshow(err, cmap="magma", vmax=float(err.quantile(0.99)))
    row[2].set_title(f"relative variance {rel[where]:.3f}")
for a in ax.flat: a.set_xticks([]); a.set_yticks([])
print(f"corner / centre: {rel['corner'] / rel['center']:.1f}x")""",
    ),
    ("md", "## The study rows\n\n" + TABLE_MD),
    (
        "code",
        """from torchrt.study import format_table, run_study
from IPython.display import Markdown

# Quick mode runs one row; the full table is `torchrt study --lesson L3 --lesson L4 ...` or TORCHRT_QUICK=0.
lessons = ["L3"] if QUICK else ["L3", "L4", "L12", "L18"]
Markdown(format_table(run_study(lessons, quick=QUICK, cache_dir=CACHE)))""",
    ),
]


NB4 = [
    (
        "md",
        intro(
            "# Spending rays and defending against error (lessons L9-L16)\n\nThe film's per-pixel variance "
            "against the true error (L9), adaptive sampling (L10), pooled variance (L11), and fireflies: "
            "clamping (L14), re-weighting (L15) and path regularization (L16).",
            "04_variance_and_fireflies",
        ),
    ),
    ("code", HEAD),
    (
        "md",
        """## L9: the variance estimate misses what the samples have not found

The film keeps each pixel's sample mean and sample variance (`torchrt.film.statistics`), and the
variance of the mean is the usual estimate of the pixel's error. It is only an estimate: at 4 spp
a pixel whose few paths all missed the rare bright ones (a blurry reflection of the sky in the
glossy bunny) reports a small variance although its true error is large. Compare the middle image
with the right one: the spikes agree, the blurry reflections do not.""",
    ),
    (
        "code",
        """from torchrt.study import reference

RES = (24, 24) if QUICK else (128, 128)
ref = reference("glossy_envmap", RES, 256 if QUICK else 2048, CACHE, integrator="path", max_depth=4)  # shared with L9
out = render(load_builtin("glossy_envmap", resolution=RES), spp=4, max_depth=4, seed=1)
err = (out["color"] - ref).pow(2).mean(1)[0]
fig, ax = plt.subplots(1, 3, figsize=(12, 4))
ax[0].imshow((out["color"][0].permute(1, 2, 0) / 4).clamp(0, 1) ** (1 / 2.2)); ax[0].set_title("4 spp")
ax[1].imshow(out["variance"].mean(1)[0].log10().clamp(min=-6), cmap="magma")
ax[1].set_title("log10 estimated variance")
ax[2].imshow(err.log10().clamp(min=-6), cmap="magma"); ax[2].set_title("log10 true squared error")
for a in ax: a.set_xticks([]); a.set_yticks([])""",
    ),
    (
        "md",
        """## L10: where adaptive sampling puts the samples

Adaptive sampling renders in passes and gives the next pass's samples to the pixels whose estimated
error is largest: *budget-driven* spreads a fixed total (here 8 spp on average), *quality-driven*
stops each pixel when its error reaches a target. The samples-per-pixel map shows them gathering on
the glossy highlights and edges; the flat background gets the minimum.""",
    ),
    (
        "code",
        """from torchrt.film.adaptive import AdaptiveOptions

scene = load_builtin("glossy_envmap", resolution=RES)
passes = []
out = render(scene, spp=8, integrator="path", max_depth=4,
             adaptive=AdaptiveOptions(mode="budget", min_spp=2, passes=3), callback=passes.append)
fig, ax = plt.subplots(1, 2, figsize=(8, 4))
ax[0].imshow(out["color"][0].permute(1, 2, 0).clamp(0, 1) ** (1 / 2.2))
ax[0].set_title("budget-adaptive, 8 spp average")
ax[1].imshow(out["spp"][0, 0], cmap="viridis"); ax[1].set_title(f"samples per pixel ({len(passes)} passes)")
for a in ax: a.set_xticks([]); a.set_yticks([])""",
    ),
    (
        "md",
        """## L11: pooled variance predicts the error better

Adaptive sampling is only as good as its error estimate, and L9 showed the per-pixel one misses
rare paths. Neighbours that see the same surface (similar normal, depth, albedo and colour in the
G-buffer) have about the same integrand, so `torchrt.film.pooled.pooled_variance` replaces each
pixel's variance by a feature-weighted average over its 5x5 neighbourhood: a pixel that has not
found the highlight yet borrows the variance of one that has. To score both estimates fairly, the
*expected* squared error of each pixel is taken from other renders with other seeds, and the rank
(Spearman) correlation of each estimate with it is printed in the titles: higher is better.""",
    ),
    (
        "code",
        """from torchrt.film.pooled import correlation, pooled_variance

renders = [render(scene, spp=4, integrator="path", max_depth=4, seed=1200 + s) for s in range(8 if QUICK else 16)]
first = renders[0]
estimates = {
    "per-pixel variance": first["variance"].mean(1),
    "pooled variance": pooled_variance(first["variance"], first["normal"], first["depth"], first["albedo"],
                                       color=first["color"]).mean(1),
}
expected = torch.stack([(o["color"] - ref).pow(2).mean(1) for o in renders[1:]]).mean(0)  # other seeds' error
rho = {name: correlation(v, expected, method="spearman") for name, v in estimates.items()}
fig, ax = plt.subplots(1, 3, figsize=(12, 4))
for a, (name, v) in zip(ax, [*estimates.items(), (f"expected squared error ({len(renders) - 1} renders)", expected)]):
    a.imshow(v[0].clamp(min=1e-6).log10(), cmap="magma", vmin=-6, vmax=float(expected.clamp(min=1e-6).log10().max()))
    a.set_title(f"log10 {name}" + (f"\\nrank correlation {rho[name]:.2f}" if name in rho else ""))
    a.set_xticks([]); a.set_yticks([])
rho""",
    ),
    (
        "md",
        """## L14-L16: fireflies, clamping, re-weighting, regularization

A mirror sphere lit by a small light is the worst case of L13: a diffuse bounce that happens to hit
the mirror and then the light returns a huge value, once in many thousands of paths. These
fireflies grow in number with the spp at first. The defences trade bias for variance: **clamping**
each indirect sample at 3 (L14) removes most of the variance and darkens the image a little;
**DeCoro rejection** and **Zirr re-weighting** (L15) act on outliers only, judged against the
pixel's other samples or its brightness level; **path regularization** (L16) roughens what is seen
after a diffuse bounce, so the light's reflection becomes a soft lobe the light sample can find,
with no darkening.""",
    ),
    (
        "code",
        """scene = load_builtin("mirror_sphere_small_light", resolution=RES)
kw = dict(max_depth=6, hide_emitters="specular", spp=16, seed=3)  # the light and its mirror image hidden
variants = {"plain": {}, "clamp indirect at 3": dict(clamp=3.0, clamp_indirect_only=True),
            "DeCoro rejection": dict(outliers="decoro"), "Zirr re-weighting": dict(outliers="zirr"),
            "regularized": dict(regularize=0.5)}
fig, ax = plt.subplots(1, len(variants), figsize=(4 * len(variants), 4))
for a, (name, opts) in zip(ax, variants.items()):
    img = render(scene, **kw, **opts)["color"]
    a.imshow(img[0].permute(1, 2, 0).clamp(0, 1) ** (1 / 2.2))
    a.set_title(name); a.set_xticks([]); a.set_yticks([])""",
    ),
    (
        "md",
        "## The study rows\n\n" + TABLE_MD + " Quick mode runs L9 and L11; `TORCHRT_QUICK=0` (or "
        "`torchrt study --lesson L9 ...`) runs them all.",
    ),
    (
        "code",
        """from torchrt.study import format_table, run_study
from IPython.display import Markdown

lessons = ["L9", "L11"] if QUICK else ["L9", "L10", "L11", "L14", "L15", "L16"]
Markdown(format_table(run_study(lessons, quick=QUICK, cache_dir=CACHE)))""",
    ),
]

NB5 = [
    (
        "md",
        intro(
            "# The hybrid 1-spp pipeline and denoising (lesson L17)\n\nOne path per pixel and a first-hit "
            "G-buffer per frame, then the denoisers of the `denoise` package: temporal accumulation through "
            "motion-vector reprojection, SVGF's variance-guided a-trous filter (Schied et al. 2017), a "
            "SEED-style variance-driven bilateral filter, and Intel Open Image Denoise per frame.",
            "05_denoising",
        ),
    ),
    ("code", HEAD),
    (
        "code",
        """import denoise
from denoise.evaluate import evaluate
from denoise.study import SCENE

RES = (48, 32) if QUICK else (160, 120)
FRAMES = 6 if QUICK else 16
seq = torchrt.render_sequence(SCENE, range(FRAMES), spp=1, reference_spp=16 if QUICK else 256,
                              cache_dir=CACHE / "nb05", overrides={"resolution": list(RES)}, max_depth=3,
                              progress=False)
last = seq.outputs[-1]
print(sorted(last))""",
    ),
    ("md", "## The G-buffer of one frame: what the denoisers see besides the noisy colour"),
    (
        "code",
        """def show(img, ax, title, cmap=None):
    img = img[0].float()
    ax.imshow(img.permute(1, 2, 0).clamp(0, 1) ** (1 / 2.2) if img.shape[0] == 3 else img[0], cmap=cmap)
    ax.set_title(title); ax.set_xticks([]); ax.set_yticks([])

fig, ax = plt.subplots(2, 4, figsize=(14, 6))
show(last["color"], ax[0, 0], "1 spp colour")
show(last["albedo"], ax[0, 1], "albedo")
show(last["normal"] * 0.5 + 0.5, ax[0, 2], "normal")
show(last["depth"].clamp(max=20), ax[0, 3], "depth", "magma")
show(last["emission"], ax[1, 0], "emission (kept out of the filters)")
show(last["motion"].norm(dim=1, keepdim=True), ax[1, 1], "|motion| (pixels)", "viridis")
show(last["mesh_id"], ax[1, 2], "mesh id", "tab20")
show(torchrt.execution.sequence.irradiance(last), ax[1, 3], "demodulated irradiance")""",
    ),
    ("md", "## SVGF stage by stage: history length, variance, output"),
    (
        "code",
        """state, outs = None, []
for frame in seq.outputs:
    out, state = denoise.svgf(dict(frame.items()), state)
    outs.append(out)
variance = (state.moments[:, 1:2] - state.moments[:, :1] ** 2).clamp(min=0)
fig, ax = plt.subplots(1, 4, figsize=(14, 3.5))
show(state.history_len / state.history_len.max(), ax[0], "history length (disocclusions reset it)", "viridis")
show(variance.sqrt() / variance.sqrt().max().clamp(min=1e-6), ax[1], "temporal luminance std", "magma")
show(outs[-1], ax[2], "SVGF")
show(seq.references[-1], ax[3], "reference")""",
    ),
    ("md", "## Every method on the same frames, scored against the references"),
    (
        "code",
        """try:
    import pyoidn  # noqa: F401
    with_oidn = True
except ImportError:
    with_oidn = False
methods = ["noisy", "temporal", "atrous", "bilateral", "svgf", "asvgf"]
methods += ["oidn", "temporal_oidn"] if with_oidn else []
results = evaluate([dict(o.items()) for o in seq.outputs], seq.references, methods,
                   warmup=min(8, FRAMES - 2), progress=False)
fig, ax = plt.subplots(1, 2, figsize=(12, 4))
for r in results:
    ax[0].semilogy(r.per_frame["relmse"], label=r.name)
ax[0].set_title("relMSE per frame"); ax[0].set_xlabel("frame"); ax[0].legend()
ax[1].bar([r.name for r in results], [r.temporal.get("all", 0) for r in results])
ax[1].set_title("temporal error (flicker against the reference)")
for r in results:
    print(f"{r.name:14s} relMSE {r.mean('relmse'):.4f}  s/frame {sum(r.seconds) / len(r.seconds):.3f}")""",
    ),
    (
        "md",
        """## The denoised images side by side (last frame)

Each method's output beside the noisy input and the reference. The temporal methods have seen the whole
sequence; `asvgf` drops history where the shading changed (the moving ball's shadow), `temporal_oidn` hands
SVGF's accumulated colour to OIDN.""",
    ),
    (
        "code",
        """panels = [("noisy 1 spp", seq.outputs[-1]["color"])]
panels += [(r.name, r.last) for r in results if r.name != "noisy"]
panels.append(("reference", seq.references[-1]))
fig, ax = plt.subplots(1, len(panels), figsize=(2.4 * len(panels), 2.4))
for a, (name, img) in zip(ax, panels):
    show(img, a, name)
fig.tight_layout()""",
    ),
]


NB6 = [
    (
        "md",
        intro(
            "# Does blue noise survive the denoiser? The sampler x denoiser matrix (beyond the talk)\n\n"
            "Lesson L8 says that blue-noise error (ZSobol spreads the error of neighbouring pixels apart) sits "
            "at high frequencies, \"which denoisers remove better\". Here every sampler renders the same short "
            "animated sequence, every denoiser cleans it, and the error after denoising is compared with the "
            "independent sampler's at the same number of samples. The numbers of the full-size matrix are in "
            "benchmarks/RESULTS.md; this notebook runs a small one.",
            "06_sampler_denoiser_matrix",
        ),
    ),
    ("code", HEAD),
    (
        "code",
        """from denoise.matrix import matrix_figure, matrix_table, sampler_denoiser_matrix

small = dict(scenes=("animated_room.json",), spps=(1, 4), frames=6, warmup=2, resolution=(48, 36),
             reference_spp=64, denoisers=("noisy", "atrous", "bilateral", "svgf"))
full = dict(frames=8, warmup=4, resolution=(96, 72), reference_spp=256)
cells = sampler_denoiser_matrix(cache_dir=CACHE / "nb06", **(small if QUICK else full))
print(len(cells), "cells")""",
    ),
    (
        "md",
        """## The matrix as a table

Each cell is the error after denoising and, in brackets, its ratio to the independent sampler's at the same
spp: below 1 the sampler helps that denoiser. The second column is where the noisy input's error sits: the
fraction of its power above half the Nyquist frequency (white noise gives about 0.8 at these sizes).""",
    ),
    (
        "code",
        """from IPython.display import Markdown

Markdown("\\n".join(matrix_table(cells, "flip" if all(c.flip == c.flip for c in cells) else "relmse")))""",
    ),
    (
        "md",
        """## The heat map

Blue below 1 (the sampler helps), red above. Read a column: does the better sample pattern still pay after this
denoiser? In the full-size matrix, at 1 spp ZSobol lowers FLIP after every denoiser by 2-15% and least after
SVGF, whose temporal accumulation averages over frames rather than over neighbouring pixels; at 4 spp every
low-discrepancy sampler helps every denoiser.""",
    ),
    (
        "code",
        """from IPython.display import Image

Image(filename=str(matrix_figure(cells, CACHE / "nb06" / "matrix.png", "relmse")))""",
    ),
]


def write(path: Path, cells: list[tuple[str, str]]) -> None:
    nb = nbf.v4.new_notebook()
    nb.cells = [nbf.v4.new_markdown_cell(src) if kind == "md" else nbf.v4.new_code_cell(src) for kind, src in cells]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbf.write(nb, path)


if __name__ == "__main__":
    out = Path(__file__).resolve().parents[1] / "notebooks"
    out.mkdir(exist_ok=True)
    write(out / "01_monte_carlo_and_ao.ipynb", NB1)
    write(out / "02_sample_patterns.ipynb", NB2)
    write(out / "03_light_sampling.ipynb", NB3)
    write(out / "04_variance_and_fireflies.ipynb", NB4)
    write(out / "05_denoising.ipynb", NB5)
    write(out / "06_sampler_denoiser_matrix.ipynb", NB6)
    print(sorted(p.name for p in out.glob("*.ipynb")))
