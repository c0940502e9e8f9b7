"""Samples per second of every sampler: 1M lanes x 8 dimensions (4 pairs), in one process.

Run: ``python benchmarks/bench_samplers.py [--lanes N] [--out benchmarks/RESULTS.md]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_rays import write_section

from torchrt.sampling.samplers import SAMPLER_TYPES, Sampler


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lanes", type=int, default=1 << 20)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    pix = torch.arange(args.lanes) % 4096
    idx = torch.arange(args.lanes) // 4096
    rows = ["| sampler | M samples/s (1 dimension = 1 sample) | s per 1M lanes x 8 dims |", "|---|---:|---:|"]
    for name in SAMPLER_TYPES:
        s = Sampler(name, spp=256, seed=1, width=64, height=64)
        best = float("inf")
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            for dim in range(0, 8, 2):
                s.get_2d(pix, idx, dim)
            best = min(best, time.perf_counter() - t0)
        rate = args.lanes * 8 / best / 1e6
        rows.append(f"| {name} | {rate:.1f} | {best:.3f} |")
        print(rows[-1], flush=True)
    text = "\n".join(rows)
    if args.out:
        write_section(args.out, "samplers", "Samplers: samples per second (1M lanes x 8 dimensions)", args, text,
                      command=f"--lanes {args.lanes}", options=f"{args.lanes:,} lanes, best of {args.repeats}")  # fmt: skip


if __name__ == "__main__":
    main()
