"""Splitting in next-event estimation: several shadow rays per vertex by the light BVH's split cut.

For each scene and each light budget ``split_lights`` (1 is one light sample per vertex, the
plain light BVH), S independent renders (``--seeds``) of the ``direct`` integrator at ``--spp``
give the estimator's per-pixel variance (the unbiased sample variance over seeds of each pixel,
averaged over pixels and channels; no reference is needed, and no reference noise enters it)
and the median seconds per sample of a warm render in this process. The efficiency ratio
``(Var_1 t_1) / (Var_k t_k)`` is how many times less time the budget ``k`` needs than one light
sample for the same variance (above 1, splitting wins at equal time).

Unbiasedness check: the mean over seeds of each budget's images against the one-light mean, as
``|mean difference| / its standard error`` averaged over channels (``bias z``; about 0.8 for
two unbiased estimators of the same image).

Scenes: ``many_lights`` with K = 16 ... 100,000 small sphere lights (hidden emitters, as the
study's L4) and the two-sphere-light room (``two_sphere_lights``).

Run: ``python benchmarks/bench_nee_splitting.py [--counts 16 256 4096 100000] [--budgets 1 2 4 8 16]``
(prints a markdown table).

The equal-time check (once a test, moved here because wall clock does not belong in the test suite):
``--check MIN`` exits with status 1 when, on any ``many_lights`` scene, the largest budget's efficiency
against one light sample is below ``MIN``; e.g. ``--counts 1024 --budgets 1 8 --resolution 48 36 --spp 8
--seeds 3 --no-room --check 1.0`` is the old test (8 lights per vertex on 1,024 lights win at equal time).
"""

from __future__ import annotations

import argparse
import math
import time

import torch
from _machine import cpu_model, load_average

from torchrt import render
from torchrt.lights.light_bvh import DEFAULT_SPLIT_THRESHOLD
from torchrt.scene.builtin import load_builtin


def measure(scene_name: str, options: dict[str, int], args: argparse.Namespace, budget: int,
            threshold: float) -> tuple[torch.Tensor, float]:  # fmt: skip
    """The stacked images over seeds (S,3,H,W) and the median seconds per sample."""
    scene = load_builtin(scene_name, resolution=tuple(args.resolution), **options)
    scene.build()
    kw = {"integrator": "direct", "sampler": "independent", "light_sampler": "bvh", "hide_emitters": True,
          "split_lights": budget, "split_threshold": threshold}  # fmt: skip
    render(scene, spp=1, seed=0, **kw)  # warm-up: light set, material table, first calls
    images, times = [], []
    for s in range(args.seeds):
        t0 = time.perf_counter()
        images.append(render(scene, spp=args.spp, seed=1000 + s, **kw)["color"][0])
        times.append(time.perf_counter() - t0)
    times.sort()
    pixels = args.resolution[0] * args.resolution[1]
    return torch.stack(images).double(), times[len(times) // 2] / (args.spp * pixels)


def bias_z(a: torch.Tensor, b: torch.Tensor) -> float:
    """Mean over channels of |mean(a) - mean(b)| / standard error, the means over seeds and pixels."""
    s = a.shape[0]
    da, db = a.mean(dim=(2, 3)), b.mean(dim=(2, 3))  # (S,3) image means per seed
    diff = da.mean(0) - db.mean(0)
    se = (da.var(0) / s + db.var(0) / s).sqrt().clamp(min=1e-300)
    return float((diff.abs() / se).mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--counts", type=int, nargs="+", default=[16, 256, 4096, 100_000])
    ap.add_argument("--budgets", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    ap.add_argument("--threshold", type=float, default=DEFAULT_SPLIT_THRESHOLD)
    ap.add_argument("--resolution", type=int, nargs=2, default=[64, 48])
    ap.add_argument("--spp", type=int, default=4)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-room", action="store_true", help="leave out the two-sphere-light room")
    ap.add_argument("--check", type=float, default=None, metavar="MIN",
                    help="exit 1 when the largest budget's efficiency on a many_lights scene is below MIN")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"{cpu_model()}, {args.threads} torch threads, torch {torch.__version__}; load {load_average():.2f}. "
          f"{args.resolution[0]}x{args.resolution[1]}, {args.spp} spp, {args.seeds} seeds, direct lighting, "
          f"threshold {args.threshold}.\n")  # fmt: skip
    print("| scene | lights per vertex | variance | us / sample | variance 1 / k | time k / 1 | efficiency vs 1 "
          "| bias z |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    scenes = [("many_lights", {"count": k}) for k in args.counts]
    if not args.no_room:
        scenes.append(("two_sphere_lights", {}))
    t_start = time.perf_counter()
    below = []
    for name, opts in scenes:
        label = f"many_lights {opts['count']:,}" if opts else name
        base, base_t = None, math.nan
        for budget in args.budgets:
            imgs, t = measure(name, opts, args, budget, args.threshold)
            var = float(imgs.var(0).mean())
            if base is None:
                base, base_var, base_t = imgs, var, t
            eff = (base_var * base_t) / max(var * t, 1e-300)
            print(f"| {label} | {budget} | {var:.4g} | {t * 1e6:.2f} | {base_var / var:.2f} | {t / base_t:.2f} "
                  f"| {eff:.2f} | {bias_z(imgs, base):.2f} |", flush=True)  # fmt: skip
        if args.check is not None and opts and eff < args.check:
            below.append(f"{label}: {args.budgets[-1]} lights per vertex {eff:.2f}x at equal time, below {args.check}")
    print(f"\nTotal {time.perf_counter() - t_start:.0f} s.")
    if below:
        print("check failed:\n" + "\n".join(below))
        raise SystemExit(1)


if __name__ == "__main__":
    main()
