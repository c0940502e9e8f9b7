"""Render the Mitsuba 3 references of the validation scenes into tests/data/references/.

For each scene (the Cornell box, ``scenes/cornell_box.xml`` at 64x64, and the files of
``scenes/validation/``) this writes

- ``tests/data/references/<scene>.exr``: channels ``color`` (EXR R, G, B: the per-pixel mean
  of the spp path-traced samples) and ``variance`` (``variance.R/G/B``: the variance of that
  mean, ``(m2 - m1^2) / spp * spp / (spp - 1)`` with ``m1``, ``m2`` the first and second
  moments of the pixel's samples), with ``spp``, ``variant``, ``mitsuba_version``,
  ``max_depth``, ``seed``, ``passes``, ``scene`` and ``render_seconds`` in the EXR header
  (``torchrt.io.exr.read_exr_metadata``);
- ``tests/data/references/<scene>.png``: an sRGB preview (its exposure is in the log line).

Compare a torchrt render with a reference with ``torchrt.testing.ztest.pixel_ztest``.

Rendering: Mitsuba loads the XML, and the scene's own integrator (``path`` with the scene's
``max_depth``, checked against torchrt's importer) computes every sample; this script draws the
samples itself, like ``mi.render`` does: one ``independent`` sampler, film positions uniform in
each pixel (a box filter: a sample counts for its own pixel only), so each pixel's samples are
i.i.d. The XML's film filter and sampler are therefore not used (the Cornell box XML has
Mitsuba's default Gaussian filter); its resolution is. The sample values come back to Python
and their moments are accumulated per pixel in float64 (centred, merged over passes of at most
``--pass-spp`` samples with seeds ``seed``, ``seed + 1``, ...). Mitsuba's own ``moment``
integrator is not used: it records moments of the samples' CIE XYZ values, from which the
variances of R, G and B cannot be recovered, and its float32 film sums cannot resolve sky
pixels, whose relative per-sample variance is ~5e-7 (below float32 rounding of ``m2``). As a
check, the variance of the pass means is compared with the moment-based variance
(``between/moment``: 0.995-1.009 for these scenes).

Variants: ``llvm_ad_rgb`` (the default where it runs) traces all samples of a pass at once and
takes about 15-40 s per scene at 8192 spp on two shared cores; ``scalar_rgb`` loops over the
samples in Python (about 3-5 us a sample, 4 times slower), so its default is 2048 spp (about
20-40 s per scene). Mitsuba's LLVM variants need libLLVM >= 16: with Debian 12's LLVM 15 they
abort ("Cannot select ... fminimum"); ``apt-get install -y libllvm19`` and
``DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1`` fix that, and
``benchmarks/_mitsuba.py`` (used here) sets the variable itself when it finds such a library.

Rerun (from the repository root; needs ``pip install 'torchrt[references]'``)::

    .venv/bin/python scripts/make_references.py                     # all scenes, best variant
    .venv/bin/python scripts/make_references.py point_light --spp 1024 --variant scalar_rgb
    .venv/bin/python scripts/make_references.py --list

The references are deterministic for a given variant, Mitsuba version, spp, pass size and seed.
A torchrt render compared with them should use a few thousand spp: the sample distributions
are skewed (Russian roulette, caustics, the sun seen through glass), so the normal
approximation of the z-test is loose at low spp. Two independent Mitsuba renders (other seeds)
against these references: at 1024 spp, 99.0-99.3% of the pixels pass at alpha = 0.01 (max |z|
3.9-4.6, the Sidak verdict holds); at 8192 spp, 99.5-99.6% (max |z| <= 3.8); at alpha = 0.001,
99.8-100%.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._mitsuba import MitsubaUnavailable, best_variant, import_mitsuba  # noqa: E402
from torchrt.io.exr import write_exr  # noqa: E402
from torchrt.io.png import write_png  # noqa: E402
from torchrt.scene.mitsuba import mitsuba_to_dict  # noqa: E402

OUT = ROOT / "tests" / "data" / "references"


@dataclass(frozen=True)
class ValidationScene:
    """A reference scene: its XML file, the ``$name`` values it is loaded with, and its max_depth."""

    path: Path
    defaults: dict[str, str]
    max_depth: int
    features: str


SCENES = {
    "cornell_box": ValidationScene(
        ROOT / "scenes" / "cornell_box.xml",
        {"res": "64"},
        8,
        "rectangles and cubes, diffuse, one-sided rectangular area light",
    ),
    "point_light": ValidationScene(
        ROOT / "scenes" / "validation" / "point_light.xml",
        {},
        5,
        "diffuse floor, wall, cube and sphere, one point light",
    ),
    "sphere_lights": ValidationScene(
        ROOT / "scenes" / "validation" / "sphere_lights.xml",
        {},
        5,
        "diffuse room and box, smooth plastic sphere, two spherical area lights",
    ),
    "envmap_materials": ValidationScene(
        ROOT / "scenes" / "validation" / "envmap_materials.xml",
        {},
        6,
        "rotated envmap (sky.exr), diffuse ground, rough gold (GGX), glass, rough glass (GGX) spheres",
    ),
    "mitsuba_defaults": ValidationScene(
        ROOT / "scenes" / "validation" / "mitsuba_defaults.xml",
        {},
        6,
        "Mitsuba's defaults: rough gold, rough glass and rough plastic (Beckmann), emitters without a BSDF",
    ),
    "spot_directional": ValidationScene(
        ROOT / "scenes" / "validation" / "spot_directional.xml",
        {},
        4,
        "a spot light (lookat, default cutoff and beam) and a directional light over diffuse shapes",
    ),
    "orthographic": ValidationScene(
        ROOT / "scenes" / "validation" / "orthographic.xml",
        {},
        4,
        "an orthographic sensor (scaled to_world) over diffuse shapes under a rectangular area light",
    ),
    "checkerboard": ValidationScene(
        ROOT / "scenes" / "validation" / "checkerboard.xml",
        {},
        4,
        "checkerboard-textured diffuse rectangle and sphere (to_uv scales), area light and constant sky",
    ),
    "bitmap": ValidationScene(
        ROOT / "scenes" / "validation" / "bitmap.xml",
        {},
        3,
        "an 8-bit PNG on diffuse reflectance: bilinear on a rectangle, nearest and mirror-wrapped on a sphere",
    ),
    "textured_shapes": ValidationScene(
        ROOT / "scenes" / "validation" / "textured_shapes.xml",
        {},
        4,
        "textures on plastic, conductor colour and roughness, dielectric roughness; cube, disk, rotated "
        "sphere and OBJ uv; a scene-level texture by reference",
    ),
}


def scene_max_depth(scene) -> int:
    """The ``max_depth`` of the scene's ``path`` integrator, as Mitsuba read it."""
    text = str(scene.integrator())
    match = re.search(r"max_depth\s*=\s*(-?\d+)", text)
    if scene.integrator().class_name() != "PathIntegrator" or match is None:
        raise SystemExit(f"expected the scene's integrator to be 'path', got {text}")
    return int(match.group(1))


def trace_pass(mi, scene, seed: int, spp: int) -> np.ndarray:
    """``spp`` path-traced samples of every pixel: a (H*W, spp, 3) float32 array, pixels in row-major order.

    Each sample's film position is uniform in its pixel (a box filter) and every random number
    comes from one ``independent`` sampler seeded with ``seed``, as in ``mi.render``; the
    scene's own integrator computes the radiance, times the sensor's ray weight.
    """
    sensor, integrator = scene.sensors()[0], scene.integrator()
    width, height = (int(v) for v in sensor.film().size())
    sampler = mi.load_dict({"type": "independent"})
    if mi.variant().startswith("scalar"):
        out = np.empty((width * height, spp, 3), dtype=np.float32)
        sampler.seed(seed)
        for pixel in range(width * height):
            x, y = pixel % width, pixel // width
            for k in range(spp):
                u = sampler.next_2d()
                position = mi.Point2f((x + u[0]) / width, (y + u[1]) / height)
                ray, weight = sensor.sample_ray_differential(0.0, sampler.next_1d(), position, sampler.next_2d())
                color, _, _ = integrator.sample(scene, sampler, ray)
                out[pixel, k] = [weight[i] * color[i] for i in range(3)]
                sampler.advance()
        return out
    import drjit as dr

    lanes = width * height * spp
    sampler.seed(dr.opaque(mi.UInt32, seed), lanes)
    pixel = dr.arange(mi.UInt32, lanes) // spp
    x, y = mi.Float(pixel % width), mi.Float(pixel // width)
    u = sampler.next_2d()
    position = mi.Point2f((x + u.x) / width, (y + u.y) / height)
    ray, weight = sensor.sample_ray_differential(0.0, sampler.next_1d(), position, sampler.next_2d())
    color, _, _ = integrator.sample(scene, sampler, ray)
    color = weight * color
    dr.eval(color)
    return np.stack([np.asarray(color[i]) for i in range(3)], -1).reshape(width * height, spp, 3)


def render(mi, name: str, spec: ValidationScene, spp: int, pass_spp: int, seed: int) -> dict:
    """The per-pixel mean and variance of the mean of ``spp`` samples (float64), from passes of ``pass_spp``."""
    scene = mi.load_file(str(spec.path), **spec.defaults)
    depth = scene_max_depth(scene)
    torchrt_depth = mitsuba_to_dict(spec.path, **spec.defaults)["render"]["max_depth"]
    if not depth == torchrt_depth == spec.max_depth:
        raise SystemExit(
            f"{name}: max_depth is {depth} in Mitsuba, {torchrt_depth} in torchrt's importer, {spec.max_depth} expected"
        )
    passes = math.ceil(spp / pass_spp)
    if spp % passes:
        raise SystemExit(f"--spp {spp} must split into equal passes of at most {pass_spp} samples")
    n = spp // passes
    width, height = (int(v) for v in scene.sensors()[0].film().size())
    mean = np.zeros((width * height, 3))
    m2 = np.zeros((width * height, 3))  # sum of squared deviations from the mean
    pass_means = []
    start = time.perf_counter()
    for k in range(passes):
        samples = trace_pass(mi, scene, seed + k, n).astype(np.float64)
        if not np.isfinite(samples).all():
            raise SystemExit(f"{name}: pass {k} has non-finite samples")
        mean_k = samples.mean(1)
        m2_k = ((samples - mean_k[:, None]) ** 2).sum(1)
        # Chan et al.'s pairwise update: merge (k * n samples) with (n samples).
        done = k * n
        delta = mean_k - mean
        mean = mean + delta * n / (done + n)
        m2 = m2 + m2_k + delta**2 * done * n / (done + n)
        pass_means.append(mean_k)
    seconds = time.perf_counter() - start
    variance = m2 / (spp - 1) / spp  # sample variance / spp: the variance of the pixel mean
    check = ""
    if passes > 1:
        var_between = np.var(np.stack(pass_means), axis=0, ddof=1) / passes  # of the mean, from the pass means
        ok = variance > 0
        check = f", between/moment variance {float(np.mean(var_between[ok] / variance[ok])):.3f}"
    print(
        f"  {name}: {width}x{height}, {spp} spp in {passes} passes, max_depth {depth}, {seconds:.1f} s, "
        f"mean colour {np.round(mean.mean(0), 4).tolist()}{check}"
    )
    shape = (height, width, 3)
    return {
        "color": mean.reshape(shape),
        "variance": variance.reshape(shape),
        "seconds": seconds,
        "passes": passes,
        "max_depth": depth,
    }


def preview_exposure(color: torch.Tensor) -> float:
    """An exposure (in stops, half-stop steps) that maps the 95th luminance percentile to about 0.8."""
    lum = 0.2126 * color[0, 0] + 0.7152 * color[0, 1] + 0.0722 * color[0, 2]
    p95 = float(torch.quantile(lum.flatten(), 0.95))
    return 0.0 if p95 <= 0 else min(max(round(2 * math.log2(0.8 / p95)) / 2, -10.0), 4.0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="*", help=f"scenes to render (default all: {', '.join(SCENES)})")
    parser.add_argument(
        "--variant", default="auto", help="Mitsuba variant, or auto: llvm_ad_rgb if it runs, else scalar_rgb"
    )
    parser.add_argument(
        "--spp", type=int, default=None, help="samples per pixel (default 8192 for llvm, 2048 for scalar)"
    )
    parser.add_argument("--pass-spp", type=int, default=512, help="samples per pixel of one render pass (default 512)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first pass (default 0)")
    parser.add_argument("--out", type=Path, default=OUT, help=f"output folder (default {OUT.relative_to(ROOT)})")
    parser.add_argument("--list", action="store_true", help="list the scenes and exit")
    args = parser.parse_args(argv)
    if args.list:
        for name, spec in SCENES.items():
            print(f"{name}: {spec.path.relative_to(ROOT)} (max_depth {spec.max_depth}): {spec.features}")
        return 0
    names = args.scenes or list(SCENES)
    unknown = [n for n in names if n not in SCENES]
    if unknown:
        parser.error(f"unknown scene(s) {', '.join(unknown)}; known: {', '.join(SCENES)}")
    variant = best_variant() if args.variant == "auto" else args.variant
    try:
        mi = import_mitsuba(variant)
    except MitsubaUnavailable as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    spp = args.spp if args.spp is not None else (8192 if variant.startswith(("llvm", "cuda")) else 2048)
    if spp < 2 or args.pass_spp < 1:
        parser.error("--spp must be >= 2 and --pass-spp >= 1")
    print(f"Mitsuba {mi.__version__}, variant {variant}, {spp} spp, passes of <= {args.pass_spp} spp, seed {args.seed}")
    for name in names:
        spec = SCENES[name]
        r = render(mi, name, spec, spp, args.pass_spp, args.seed)
        color = torch.from_numpy(r["color"]).permute(2, 0, 1)[None].float()
        variance = torch.from_numpy(r["variance"]).permute(2, 0, 1)[None].float()
        metadata = {
            "scene": str(spec.path.relative_to(ROOT)),
            "spp": spp,
            "max_depth": r["max_depth"],
            "variant": variant,
            "mitsuba_version": mi.__version__,
            "seed": args.seed,
            "passes": r["passes"],
            "integrator": "the scene's path integrator; per-pixel sample moments accumulated in float64",
            "filter": "box",
            "sampler": "independent",
            "variance_of": "the pixel mean: sample variance (divisor spp - 1) / spp",
            "render_seconds": round(r["seconds"], 2),
            "made_by": "scripts/make_references.py",
        }
        if spec.defaults:
            metadata["scene_defaults"] = ", ".join(f"{k}={v}" for k, v in spec.defaults.items())
        exr = write_exr(args.out / f"{name}.exr", {"color": color, "variance": variance}, metadata)
        exposure = preview_exposure(color)
        png = write_png(args.out / f"{name}.png", color, exposure=exposure)
        print(f"  wrote {exr} ({exr.stat().st_size / 1024:.0f} KiB), {png} (exposure {exposure:+g})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
