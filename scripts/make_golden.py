"""Writes the golden renders of torchrt.testing.golden to tests/data/golden/.

Run it only for a change that is meant to alter images, and say so in the commit.
"""

from __future__ import annotations

from pathlib import Path

from torchrt.io import write_exr
from torchrt.testing.golden import GOLDEN_CASES, render_case

OUT = Path(__file__).resolve().parents[1] / "tests" / "data" / "golden"

if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    for case in GOLDEN_CASES:
        path = write_exr(OUT / f"{case.name}.exr", render_case(case))
        print(path, path.stat().st_size)
