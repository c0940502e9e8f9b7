"""Per-frame cost of the denoisers at 256x256 and 1280x720: a-trous (eager, compiled), SVGF, OIDN, in one process.

Run: ``python benchmarks/bench_denoise.py [--sizes 256x256 1280x720] [--threads N] [--repeats 3] [--no-compile]``.
Prints a markdown table. Times are the best of ``--repeats`` runs after a warm-up call (the first call of a compiled
function, reported separately, includes ``torch.compile``). "a-trous filter" is the 5 passes alone on given guides
and variance; "svgf" is a whole frame of the pipeline (demodulation, reprojection, accumulation, variance with its
spatial fallback where the history is short, 5 passes) on a panning sequence in steady state, with the fused
native kernels (``denoise/native.py``, the default on CPU float32) and with the tensor code alone
(``DENOISE_NATIVE=0``); its stages are timed separately (``--stages``). "oidn" is ``pyoidn.denoise`` (colour +
albedo + normal, HDR) and uses OIDN's own thread pool, not torch's. The ratio column divides by OIDN high's time.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable

import torch
from _machine import cpu_model, load_average

from denoise import SVGFParams, atrous, demodulate_frame, make_guides, make_method, spatial_variance, svgf
from denoise.variance import luminance_moments


def machine() -> str:
    cpu = cpu_model()
    load = load_average()
    return (
        f"{cpu}, {os.cpu_count()} cores (load average {load:.1f} at the start); Python {platform.python_version()}, "
        f"torch {torch.__version__} ({torch.get_num_threads()} threads)"
    )


def frame(t: int, h: int, w: int, velocity: float = 2.0, seed: int = 0) -> dict[str, torch.Tensor]:
    """A panning test frame: wall, box, slanted floor, a light and sky, 1-spp-like multiplicative noise."""
    s = min(h, w) / 64.0
    y = (torch.arange(h, dtype=torch.float32)[:, None].expand(h, w) + 0.5) / s
    u = (torch.arange(w, dtype=torch.float32)[None, :].expand(h, w) + 0.5 - velocity * t) / s
    depth = torch.full((h, w), 10.0)
    mesh = torch.zeros(h, w)
    normal = torch.zeros(3, h, w)
    normal[2] = 1.0
    checker = ((torch.floor(u / 8) + torch.floor(y / 8)) % 2 == 0).float()
    albedo = torch.stack([0.3 + 0.5 * checker, 0.3 + 0.2 * checker, 0.2 + 0.1 * checker])
    illum = 0.5 + 0.3 * torch.sin(u / 9.0) * torch.cos(y / 11.0)
    box = (torch.remainder(u, 64) >= 16) & (torch.remainder(u, 64) < 40) & (y >= 12) & (y < 40)
    mesh[box], depth[box] = 1.0, 4.0
    floor = y >= 48
    mesh[floor] = 2.0
    depth = torch.where(floor, 6.0 - 0.05 * (y - 48), depth)
    normal[:, floor] = torch.tensor([0.0, 0.6, 0.8])[:, None]
    sky = (torch.remainder(u, 64) < 8) & (y < 8)
    mesh[sky], depth[sky] = -1.0, float("inf")
    albedo[:, sky], normal[:, sky] = 0.0, 0.0
    g = torch.Generator().manual_seed(seed * 1000 + t)
    noise = -torch.log(torch.rand(3, h, w, generator=g).clamp_min(1e-12))
    color = torch.where(sky, 0.3, albedo * illum * noise)
    motion = torch.stack([torch.full((h, w), -velocity), torch.zeros(h, w)])
    return {
        k: v[None].contiguous()
        for k, v in {
            "color": color,
            "albedo": albedo,
            "normal": normal,
            "depth": depth[None],
            "mesh_id": mesh[None],
            "motion": motion,
            "emission": torch.zeros(3, h, w),
        }.items()
    }


def svgf_stages(frames: list[dict[str, torch.Tensor]], params: SVGFParams) -> dict[str, float]:
    """Seconds per stage of one steady-state SVGF frame (the best of the last frames), by timing the functions
    ``denoise.svgf`` calls."""
    import importlib

    module = importlib.import_module("denoise.svgf")
    names = ("demodulate_frame", "make_guides", "luminance_moments", "reproject", "accumulate", "estimate_variance",
             "atrous_step", "remodulate_frame")  # fmt: skip
    original = {n: getattr(module, n) for n in names}
    spent = dict.fromkeys(names, 0.0)

    def timed(name: str, fn: Callable) -> Callable:
        def call(*a: object, **k: object) -> object:
            t0 = time.perf_counter()
            out = fn(*a, **k)
            spent[name] += time.perf_counter() - t0
            return out

        return call

    _, state = module.svgf(frames[0], None, params)
    for fr in frames[1:4]:
        _, state = module.svgf(fr, state, params)
    try:
        for n in names:
            setattr(module, n, timed(n, original[n]))
        count = 0
        for fr in frames[4:]:
            _, state = module.svgf(fr, state, params)
            count += 1
    finally:
        for n in names:
            setattr(module, n, original[n])
    return {n: spent[n] / count for n in names}


def best_of(fn: Callable[[], object], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def first_call(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", default=["256x256", "1280x720"], help="WIDTHxHEIGHT")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--stages", action="store_true", help="time each stage of an SVGF frame (native kernels)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"Machine: {machine()}\n", flush=True)
    rows = ["| method | size | ms per frame | first call (s) |", "|---|---|---:|---:|"]

    def row(name: str, size: str, seconds: float, first: float | None = None) -> None:
        rows.append(f"| {name} | {size} | {seconds * 1e3:.0f} | {'' if first is None else f'{first:.1f}'} |")
        print(rows[-1], flush=True)

    for size in args.sizes:
        w, h = (int(v) for v in size.lower().split("x"))
        frames = [frame(t, h, w) for t in range(args.repeats + 6)]
        f = frames[0]
        illum = demodulate_frame(f)
        guides = make_guides(f["depth"], f["normal"])
        var = spatial_variance(luminance_moments(illum), guides)
        row("a-trous filter, 5 passes, eager", size, best_of(lambda: atrous(illum, var, guides, 5), args.repeats))
        if not args.no_compile:
            first = first_call(lambda: atrous(illum, var, guides, 5, compile=True))
            t = best_of(lambda: atrous(illum, var, guides, 5, compile=True), args.repeats)
            row("a-trous filter, 5 passes, torch.compile", size, t, first)
        m = make_method("atrous")
        row("atrous method (spatial variance + 5 passes), eager", size, best_of(lambda: m(f), args.repeats))
        variants = [("native kernels", "1", False), ("tensor code, eager", "0", False)]
        if not args.no_compile:
            variants.append(("tensor code, torch.compile", "0", True))
        for label, flag, compiled in variants:
            os.environ["DENOISE_NATIVE"] = flag
            params = SVGFParams(compile=compiled)
            _, state = svgf(frames[0], None, params)
            for fr in frames[1:4]:  # reach steady state (history >= 4 away from disocclusions)
                _, state = svgf(fr, state, params)
            times = []
            for fr in frames[4 : 4 + args.repeats]:
                t0 = time.perf_counter()
                _, state = svgf(fr, state, params)
                times.append(time.perf_counter() - t0)
            row(f"svgf, steady state, {label}", size, min(times))
            if args.stages and flag == "1":
                for stage, seconds in svgf_stages(frames, params).items():
                    row(f"  svgf stage: {stage}", size, seconds)
        os.environ["DENOISE_NATIVE"] = "1"
        try:
            import pyoidn  # noqa: F401
        except ImportError:
            print("pyoidn not installed: no OIDN rows", flush=True)
        else:
            for quality in ("high", "fast"):
                o = make_method("oidn", quality=quality)
                first = first_call(lambda: o(f))
                row(f"oidn {quality}", size, best_of(lambda: o(f), args.repeats), first)
    print("\n" + "\n".join(rows))


if __name__ == "__main__":
    main()
