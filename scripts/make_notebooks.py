"""Write the notebooks in notebooks/ from the cells below (they call the public API only).

Run `python scripts/make_notebooks.py` after editing; the test suite executes both notebooks
with TORCHRT_QUICK=1 (small images), so they cannot rot.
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

QUICK = os.environ.get("TORCHRT_QUICK", "0") == "1"
CACHE = Path(os.environ.get("TORCHRT_CACHE", Path.home() / ".cache" / "torchrt" / "references"))
RES = (32, 32) if QUICK else (128, 128)"""

NB1 = [
    (
        "md",
        "# Monte Carlo basics and ambient occlusion (lessons L1, L2)\n\nAmbient occlusion of the bunny with "
        "uniform and cosine-weighted hemisphere sampling at the same ray budget, "
        "against a converged torchrt reference.",
    ),
    ("code", HEAD),
    (
        "code",
        """from torchrt.study import reference

ref = reference("ao_bunny", RES, 256 if QUICK else 2048, CACHE)
scene = load_builtin("ao_bunny", resolution=RES)
imgs = {k: render(scene, spp=4, integrator="ao", ao_sampling=k, seed=1)["color"] for k in ("uniform", "cosine")}
fig, ax = plt.subplots(1, 3, figsize=(12, 4))
for a, (title, img) in zip(ax, [("reference", ref), *imgs.items()]):
    a.imshow(img[0].permute(1, 2, 0).clamp(0, 1)); a.set_title(title); a.axis("off")
{k: float(((v - ref) ** 2).mean()) for k, v in imgs.items()}""",
    ),
    ("md", "## L2: variance against the sample count (independent samples)"),
    (
        "code",
        """spps = [1, 2, 4, 8] if QUICK else [1, 2, 4, 8, 16, 32]
var = [float(((render(scene, spp=n, integrator="ao", seed=7)["color"] - ref) ** 2).mean()) for n in spps]
plt.figure(figsize=(4, 3)); plt.loglog(spps, var, "o-", label="measured")
plt.loglog(spps, [var[0] / n for n in spps], "--", label="1/N"); plt.xlabel("spp"); plt.ylabel("variance"); plt.legend()
var""",
    ),
    ("md", "## The lesson table"),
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
        "# Sample patterns (lessons L6, L7, L8)\n\nPoint sets of every sampler, the elementary intervals of "
        "32 Sobol and pmj02 points, and the screen-space error spectrum of ZSobol.",
    ),
    ("code", HEAD),
    (
        "code",
        """from torchrt.sampling.samplers import SAMPLER_TYPES, Sampler

pix = torch.tensor([0])
fig, ax = plt.subplots(1, len(SAMPLER_TYPES), figsize=(3 * len(SAMPLER_TYPES), 3))
for a, name in zip(ax, SAMPLER_TYPES):
    s = Sampler(name, spp=256, seed=2, width=16, height=16)
    pts = torch.cat([s.get_2d(pix, i, 0) for i in range(256)])
    a.scatter(pts[:64, 0], pts[:64, 1], s=4, c="red"); a.scatter(pts[64:, 0], pts[64:, 1], s=2, c="gray")
    a.set_title(name); a.set_aspect("equal"); a.set_xticks([]); a.set_yticks([])""",
    ),
    ("md", "## L6: 32 points, every elementary interval 2^a x 2^(5-a) holds one point"),
    (
        "code",
        """from torchrt.study import is_net

s = Sampler("pmj02", spp=32, seed=1)
pts = torch.cat([s.get_2d(pix, i, 0) for i in range(32)]).double()
fig, ax = plt.subplots(1, 6, figsize=(18, 3))
for a, k in zip(ax, range(6)):
    nx, ny = 2**k, 2 ** (5 - k)
    for i in range(1, nx): a.axvline(i / nx, lw=0.5, c="gray")
    for j in range(1, ny): a.axhline(j / ny, lw=0.5, c="gray")
    a.scatter(pts[:, 0], pts[:, 1], s=6); a.set_title(f"{nx}x{ny}"); a.set_xticks([]); a.set_yticks([])
is_net(pts, 5)""",
    ),
    ("md", "## L7, L8: discrepancy and the screen-space error spectrum"),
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
        "# Choosing rays wisely: lights (lessons L3, L4, L12, L18)\n\nDirect lighting of a room lit by two sphere "
        "lights at 4 spp: sphere lights sampled by area or by their subtended cone (L3), the light chosen "
        "uniformly or with the light BVH (L4), and everything together (L18). Emitters seen directly are "
        "hidden so that the images show the lighting only.",
    ),
    ("code", HEAD),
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
    ("md", "## Light selection with many lights: exact variance of one light sample per shading point"),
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
    ("md", "## The study rows"),
    (
        "code",
        """from torchrt.study import format_table, run_study
from IPython.display import Markdown

# Quick mode (the test suite) runs one row; the full table is `torchrt study --lesson L3 --lesson L4 ...`.
lessons = ["L3"] if QUICK else ["L3", "L4", "L12", "L18"]
Markdown(format_table(run_study(lessons, quick=QUICK, cache_dir=CACHE)))""",
    ),
]


NB4 = [
    (
        "md",
        "# Spending rays and defending against error (lessons L9-L16)\n\nThe film's per-pixel variance "
        "against the true error (L9), adaptive sampling (L10), pooled variance (L11), and fireflies: "
        "clamping (L14), re-weighting (L15) and path regularization (L16).",
    ),
    ("code", HEAD),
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
    ("md", "## L10: where adaptive sampling puts the samples"),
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
    ("md", "## L14-L16: fireflies, clamping, re-weighting, regularization"),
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
    ("md", "The study rows (quick mode runs one; `torchrt study --lesson L9 ...` for all):"),
    (
        "code",
        """from torchrt.study import format_table, run_study
from IPython.display import Markdown

lessons = ["L9"] if QUICK else ["L9", "L10", "L11", "L14", "L15", "L16"]
Markdown(format_table(run_study(lessons, quick=QUICK, cache_dir=CACHE)))""",
    ),
]

NB5 = [
    (
        "md",
        "# The hybrid 1-spp pipeline and denoising (lesson L17)\n\nOne path per pixel and a first-hit "
        "G-buffer per frame, then the denoisers of the `denoise` package: temporal accumulation through "
        "motion-vector reprojection, SVGF's variance-guided a-trous filter (Schied et al. 2017), a "
        "SEED-style variance-driven bilateral filter, and Intel Open Image Denoise per frame.",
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
methods = ["noisy", "temporal", "atrous", "bilateral", "svgf", "asvgf"] + (["oidn", "temporal_oidn"] if with_oidn else [])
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
        """panels = [("noisy 1 spp", seq.outputs[-1]["color"])] + [(r.name, r.last) for r in results if r.name != "noisy"]
panels.append(("reference", seq.references[-1]))
fig, ax = plt.subplots(1, len(panels), figsize=(2.4 * len(panels), 2.4))
for a, (name, img) in zip(ax, panels):
    show(img, a, name)
fig.tight_layout()""",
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
    print(sorted(p.name for p in out.glob("*.ipynb")))
