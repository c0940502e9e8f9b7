"""What a command-line user meets: ``torchrt render`` timed from a fresh process, cold and warm.

Cold: a new process with empty caches (a temporary ``HOME``, ``XDG_CACHE_HOME`` and
``TORCHINDUCTOR_CACHE_DIR``), so nothing compiled or cached by an earlier run helps. Warm: the
same command again with those caches kept. Each row is the wall time of the whole command
(interpreter start, imports, scene load and BVH build, render, writing the EXR and PNG) and the
render time the command reports itself.

Run: ``python benchmarks/bench_cli.py [--out benchmarks/RESULTS.md]``.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._machine import cpu_model, load_average

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "demo (path, 512x384, 16 spp, depth 8)": ["demo"],
    "cornell_box.xml (path, 256x256, 16 spp)": [str(ROOT / "scenes" / "cornell_box.xml"), "--spp", "16"],
}


def run(args: list[str], env: dict[str, str], out: Path) -> tuple[float, float]:
    """Wall seconds of ``torchrt render ARGS -o out.exr --png out.png`` and the render time it reports."""
    cmd = [sys.executable, "-m", "torchrt", "render", *args, "-o", str(out / "x.exr"), "--png", str(out / "x.png")]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    found = re.search(r": ([0-9.]+) s \(", done.stdout)
    return wall, float(found.group(1)) if found else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="append the table to this markdown file")
    args = ap.parse_args()
    rows = ["| command | cold: wall s (render s) | warm: wall s (render s) |", "|---|---:|---:|"]
    for name, cmd in CASES.items():
        with tempfile.TemporaryDirectory(prefix="torchrt-cli-") as tmp:
            home = Path(tmp)
            env = {**os.environ, "HOME": str(home), "XDG_CACHE_HOME": str(home / ".cache"),
                   "TORCHINDUCTOR_CACHE_DIR": str(home / "inductor")}  # fmt: skip
            cold = run(cmd, env, home)
            warm = run(cmd, env, home)
        rows.append(f"| `torchrt render {' '.join(Path(c).name for c in cmd)}` ({name}) | "
                    f"{cold[0]:.1f} ({cold[1]:.1f}) | {warm[0]:.1f} ({warm[1]:.1f}) |")  # fmt: skip
        print(rows[-1], flush=True)
    head = (f"Machine: {cpu_model()}, {os.cpu_count()} cores, load average {load_average():.1f} "
            "before the run; each command a fresh process.")  # fmt: skip
    text = "\n".join(["### The command line, cold and warm (`python benchmarks/bench_cli.py`)", "", head, "", *rows])
    print(text)
    if args.out:
        with args.out.open("a") as f:
            f.write("\n" + text + "\n")


if __name__ == "__main__":
    main()
