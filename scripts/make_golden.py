"""Writes the golden renders of torchrt.testing.golden to tests/data/golden/.

Run it only for a change that is meant to alter images, and say so in the commit.

``--check`` writes nothing: it renders every case and prints, per channel, how many values differ
from the stored image and how much of the tolerance (torchrt.testing.golden.TOLERANCES) the
largest difference uses; run it under ``ATEN_CPU_CAPABILITY=avx2`` and ``=default`` as well, and on
another CPU, to measure the margin before a tolerance changes.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from torchrt.io import read_exr, write_exr
from torchrt.testing.golden import GOLDEN_CASES, compare, render_case

OUT = Path(__file__).resolve().parents[1] / "tests" / "data" / "golden"


def check() -> int:
    """Print the comparison of every case with its stored image; the number of failing cases."""
    import torch

    print(f"torch {torch.__version__}, CPU capability {torch.backends.cpu.get_cpu_capability()}")
    failing = 0
    for case in GOLDEN_CASES:
        diffs = compare(render_case(case), read_exr(OUT / f"{case.name}.exr"), exact=False)
        failing += any(not d.ok for d in diffs)
        print(case.name)
        for d in diffs:
            print(f"  {d.name:18s} {d.count:5d} out  {d.ratio:8.3f} of the tolerance used")
    return failing


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the stored images; write nothing")
    if parser.parse_args().check:
        raise SystemExit(1 if check() else 0)
    OUT.mkdir(parents=True, exist_ok=True)
    for case in GOLDEN_CASES:
        path = write_exr(OUT / f"{case.name}.exr", render_case(case))
        print(path, path.stat().st_size)
