"""Execution-layer benchmark: frames of an animation on 1 and 2 local Ray workers and in-process; per-unit cost.

1. Frames: ``render_frames`` of scenes/animated_room.json (16 frames; each unit loads, builds
   and renders its frame) with the local backend (torch's default intra-op threads, and 1
   thread) and on a local Ray cluster of 1 and of 2 workers (1 torch thread each,
   ``threads_per_unit=1``; Ray also sets ``OMP_NUM_THREADS=1`` in them). Every row is warm: the
   process (or the cluster's workers) first renders a few 8x6 frames; for Ray the cluster start
   and this warm-up are timed separately. Every backend's frames are checked to be
   bit-identical to the local ones.
2. Per-unit overhead: many tiny units through ``Backend.map``: no-op units, and 1-sample
   ``render_passes`` units of a 1x1-pixel Cornell box (``passes == spp``), local against Ray
   (2 workers); time per unit.

``TORCHRT_COMPILE=0`` (eager; the default ``auto`` would not compile batches this small either).

Run: ``python benchmarks/bench_execution.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("TORCHRT_COMPILE", "0")

import torch
from _machine import cpu_model, load_average

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torchrt
from torchrt.execution import LocalBackend, RayBackend, render_frames, render_passes

ROOT = Path(__file__).resolve().parents[1]
ROOM = ROOT / "scenes" / "animated_room.json"
CORNELL = ROOT / "scenes" / "cornell_box.json"


def machine() -> str:
    cpu = cpu_model()
    import ray

    load = load_average()
    return (
        f"{cpu}, {os.cpu_count()} cores (load average {load:.1f} at the start); Python {platform.python_version()}, "
        f"torch {torch.__version__} (default {torch.get_num_threads()} intra-op threads), ray {ray.__version__}"
    )


def _noop(shared, item):
    return item


def _warm(backend, workers: int) -> float:
    """Start the cluster (Ray) and warm its processes: imports, and a few tiny frames; returns seconds."""
    t0 = time.perf_counter()
    if isinstance(backend, RayBackend):
        backend.connect()
        backend.map(_noop, range(4 * workers), progress=False)
    tiny = {"overrides": {"resolution": [8, 6]}, "progress": False}
    render_frames(ROOM, range(2 * workers), 1, backend=backend, **tiny)
    return time.perf_counter() - t0


def frames_rows(args: argparse.Namespace) -> list[dict]:
    frames = range(args.frames)
    kw = {"overrides": {"resolution": list(args.resolution)}, "progress": False, "seed": 0}
    rows = []

    def timed(label: str, backend, threads: str, start: float | None = None) -> list:
        t0 = time.perf_counter()
        outs = render_frames(ROOM, frames, args.spp, backend=backend, **kw)
        dt = time.perf_counter() - t0
        rows.append({"label": label, "threads": threads, "seconds": dt, "start": start, "load": os.getloadavg()[0]})
        print(f"  {label}: {dt:.1f} s", flush=True)
        return outs

    default_threads = torch.get_num_threads()
    _warm(LocalBackend(), 1)
    ref = None
    if not args.skip_default_threads:
        ref = timed("local backend", LocalBackend(), f"{default_threads} (torch default)")
    torch.set_num_threads(1)
    try:
        outs = timed("local backend, 1 thread", LocalBackend(), "1")
        ref = ref if ref is not None else outs
    finally:
        torch.set_num_threads(default_threads)
    for workers in (1, 2):
        with RayBackend(num_workers=workers, threads_per_unit=1) as be:
            start = _warm(be, workers)
            outs = timed(f"Ray, {workers} worker{'s' if workers > 1 else ''}", be, f"{workers} x 1", start)
        same = all(torch.equal(a[k], b[k]) for a, b in zip(ref, outs, strict=True) for k in a)
        rows[-1]["identical"] = same
        if not same:
            raise AssertionError(f"Ray with {workers} workers gave different frames than the local backend")
    return rows


def overhead_rows(args: argparse.Namespace) -> list[dict]:
    n, spp = args.units, args.tiny_spp
    scene = torchrt.load_scene(CORNELL, resolution=[1, 1]).build()
    rows = []

    def measure(label: str, backend) -> None:
        t0 = time.perf_counter()
        backend.map(_noop, range(n), progress=False)
        noop = (time.perf_counter() - t0) / n
        t0 = time.perf_counter()
        one = render_passes(scene, spp, 1, backend=backend, progress=False, max_depth=4)
        t_one = time.perf_counter() - t0
        t0 = time.perf_counter()
        split = render_passes(scene, spp, spp, backend=backend, progress=False, max_depth=4)
        t_split = time.perf_counter() - t0
        assert all(torch.equal(one[k], split[k]) for k in one)
        rows.append({"label": label, "noop": noop, "one": t_one, "split": t_split})
        print(f"  {label}: no-op {noop * 1e3:.2f} ms/unit, 1x{spp} {t_one:.2f} s, {spp}x1 {t_split:.2f} s", flush=True)

    measure("local backend", LocalBackend())
    with RayBackend(num_workers=2, threads_per_unit=1) as be:
        _warm(be, 2)
        measure("Ray, 2 workers", be)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--resolution", type=int, nargs=2, default=(96, 72), metavar=("W", "H"))
    ap.add_argument("--spp", type=int, default=8)
    ap.add_argument("--units", type=int, default=400, help="no-op units of the overhead test")
    ap.add_argument("--tiny-spp", type=int, default=64, help="1-sample units of the 1x1-pixel render")
    ap.add_argument(
        "--skip-default-threads", action="store_true",
        help="leave out the local backend at torch's default threads (very slow on a machine shared with other work)",
    )  # fmt: skip
    ap.add_argument("--quick", action="store_true", help="2 frames at 32x24, 1 spp; 40 tiny units")
    args = ap.parse_args()
    if args.quick:
        args.frames, args.resolution, args.spp, args.units, args.tiny_spp = 2, (32, 24), 1, 40, 8
    head = machine()
    print(head, flush=True)
    print(f"frames: {args.frames} x {args.resolution[0]}x{args.resolution[1]}, {args.spp} spp", flush=True)
    frows = frames_rows(args)
    print("per-unit overhead:", flush=True)
    orows = overhead_rows(args)

    by = {r["label"]: r["seconds"] for r in frows}
    ray1, local = by["Ray, 1 worker"], by.get("local backend", by["local backend, 1 thread"])
    base = "local backend" if "local backend" in by else "local backend, 1 thread"
    w, h = args.resolution
    print()
    print(f"Machine: {head}. `TORCHRT_COMPILE=0`.")
    print()
    print(f"### {args.frames} frames of animated_room.json, {w}x{h}, {args.spp} spp (load + build + render per unit)")
    print()
    print(f"| backend | torch threads | seconds | frames/s | speed-up vs Ray 1 worker | vs {base} | start + warm-up "
          "| load avg after |")  # fmt: skip
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for r in frows:
        start = f"{r['start']:.1f} s" if r["start"] is not None else "-"
        print(f"| {r['label']} | {r['threads']} | {r['seconds']:.1f} | {args.frames / r['seconds']:.2f} | "
              f"{ray1 / r['seconds']:.2f}x | {local / r['seconds']:.2f}x | {start} | {r['load']:.1f} |")  # fmt: skip
    print()
    print(f"### Per-unit overhead ({args.units} no-op units; a 1x1-pixel Cornell box at {args.tiny_spp} spp "
          f"as 1 unit and as {args.tiny_spp} 1-sample units)")  # fmt: skip
    print()
    print(
        f"| backend | no-op unit | 1 unit of {args.tiny_spp} spp | {args.tiny_spp} units of 1 spp | per 1-sample unit |"
    )
    print("|---|---:|---:|---:|---:|")
    for r in orows:
        print(f"| {r['label']} | {r['noop'] * 1e3:.2f} ms | {r['one'] * 1e3:.0f} ms | {r['split'] * 1e3:.0f} ms | "
              f"{r['split'] / args.tiny_spp * 1e3:.2f} ms |")  # fmt: skip


if __name__ == "__main__":
    main()
