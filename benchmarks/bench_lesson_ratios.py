"""Why L5's and L18's ratios differ from the talk's: the low-discrepancy gain against the image resolution.

L5 (the bunny under a long skinny triangle light, direct lighting, 16 spp) and L18 (the two-sphere
room, 4 spp) compare samplers at the study's small resolutions. L5 is measured on its scene lit as
in the talk (``bunny_long_light``) and on the back-lit one (``bunny_skinny_light``). A pixel integrates the image over
its footprint as well as the light: the larger the footprint (the fewer the pixels), the more of a
pixel's variance is that smooth 2D integral, where Owen-scrambled Sobol points converge much
faster than random ones. This measures the ratio of per-pixel variances, independent over Sobol,
as the resolution grows towards the talk's (its images are about 1,000 pixels wide).

The variance is the unbiased per-pixel sample variance over ``--seeds`` independent renders
(Owen scrambling with another seed is another randomization), averaged over pixels: no reference
image, so no reference noise, at any resolution. For L18 the chain of the three improvements is
measured on the same scene, each factor with the others held: area -> cone sampling (independent,
uniform light choice), uniform -> light BVH (independent, cone), independent -> Sobol (cone, BVH);
their product is the combined ratio (the talk's 2.90 x 2.46 x 2.57 = 18.3). For L3, area against
cone sampling of the room's sphere lights with three light choices: uniform (L3's own setting), the
light BVH, and both lights at every vertex (``split_lights=2``), which leaves no choice of light:
what cone sampling cannot remove is what the choice of light and the visibility add.

Run: ``python benchmarks/bench_lesson_ratios.py [--sizes 24 64 128 256 512] [--seeds 4]``.
"""

from __future__ import annotations

import argparse
import time

import torch
from _machine import cpu_model, load_average

from torchrt import render
from torchrt.scene.builtin import load_builtin

#: The study's light lessons hide emitters seen directly (torchrt.study.core.LIGHT_OPTIONS).
HIDE = {"hide_emitters": True}


def pixel_variance(scene_name: str, width: int, height: int, spp: int, seeds: int, **options: object) -> float:
    """Mean over pixels and channels of the sample variance over ``seeds`` renders."""
    scene = load_builtin(scene_name, resolution=(width, height))
    imgs = torch.stack([render(scene, spp=spp, seed=300 + s, **options)["color"][0].double() for s in range(seeds)])
    return float(imgs.var(0).mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[24, 64, 128, 256, 512])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--only", choices=("L3", "L5", "L18"), help="one lesson only")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"{cpu_model()}, {args.threads} torch threads, torch {torch.__version__}; load {load_average():.2f}; "
          f"{args.seeds} seeds per cell.\n")  # fmt: skip
    t_start = time.perf_counter()
    if args.only in (None, "L5"):
        print("L5: direct lighting, 16 spp (square images), independent over Sobol\n")
        print("| scene | resolution | variance independent | variance sobol | ratio |")
        print("|---|---|---:|---:|---:|")
        for scene in ("bunny_long_light", "bunny_skinny_light"):
            for size in args.sizes:
                v = {s: pixel_variance(scene, size, size, 16, args.seeds, integrator="direct", sampler=s)
                     for s in ("independent", "sobol")}  # fmt: skip
                print(f"| {scene} | {size}x{size} | {v['independent']:.4g} | {v['sobol']:.4g} | "
                      f"{v['independent'] / v['sobol']:.2f} |", flush=True)  # fmt: skip
    if args.only in (None, "L18"):
        print("\nL18: two_sphere_lights, direct lighting, 4 spp, emitters hidden (4:3 images)\n")
        print("| resolution | area -> cone | uniform -> BVH | independent -> Sobol | product (combined) |")
        print("|---|---:|---:|---:|---:|")
        steps = [("independent", "area", "uniform"), ("independent", "cone", "uniform"), ("independent", "cone", "bvh"),
                 ("sobol", "cone", "bvh")]  # fmt: skip
        for size in args.sizes:
            w, h = size, max(1, size * 3 // 4)
            v = [pixel_variance("two_sphere_lights", w, h, 4, args.seeds, integrator="direct", sampler=s,
                                sphere_sampling=c, light_sampler=ls, **HIDE) for s, c, ls in steps]  # fmt: skip
            f = [v[i] / v[i + 1] for i in range(3)]
            print(f"| {w}x{h} | {f[0]:.2f} | {f[1]:.2f} | {f[2]:.2f} | {v[0] / v[3]:.1f} |", flush=True)
    if args.only in (None, "L3"):
        print("\nL3: two_sphere_lights at 128x96, direct lighting, 4 spp, independent sampler, emitters hidden\n")
        print("| light choice | variance area | variance cone | area / cone |")
        print("|---|---:|---:|---:|")
        choices = {"uniform (L3)": {"light_sampler": "uniform"}, "light BVH": {"light_sampler": "bvh"},
                   "both lights (split_lights=2)": {"light_sampler": "bvh", "split_lights": 2, "split_threshold": 0.0}}  # fmt: skip
        for label, sel in choices.items():
            v = {c: pixel_variance("two_sphere_lights", 128, 96, 4, args.seeds, integrator="direct",
                                   sampler="independent", sphere_sampling=c, **sel, **HIDE)
                 for c in ("area", "cone")}  # fmt: skip
            print(f"| {label} | {v['area']:.4g} | {v['cone']:.4g} | {v['area'] / v['cone']:.1f} |", flush=True)
    print(f"\nTotal {time.perf_counter() - t_start:.0f} s.")


if __name__ == "__main__":
    main()
