"""What a benchmark prints about the machine it ran on (every table names it)."""

from __future__ import annotations

import os
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo ("unknown CPU" elsewhere)."""
    info = Path("/proc/cpuinfo")
    if info.is_file():
        for line in info.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return "unknown CPU"


def load_average() -> float:
    """The 1-minute load average (NaN where the OS has none): other work on the cores skews timings."""
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
