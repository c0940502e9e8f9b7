"""How the notebooks size their work: quick mode, full mode, and a least figure size.

The notebooks run in quick mode unless ``TORCHRT_QUICK=0`` (small images and short references:
the test suite executes them that way). ``TORCHRT_FIGURE_MIN_RES=WxH`` scales every image a
notebook renders up, aspect kept, until it is at least that large, while keeping quick mode's
sample counts: that is how the executed copies in docs/notebooks are built
(``scripts/make_notebooks_html.py``), so that their figures are pictures, not blocks.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping

__all__ = ["FIGURE_MIN_RES_ENV", "QUICK_ENV", "figure_resolution", "quick_mode"]

QUICK_ENV = "TORCHRT_QUICK"
FIGURE_MIN_RES_ENV = "TORCHRT_FIGURE_MIN_RES"


def quick_mode(env: Mapping[str, str] | None = None) -> bool:
    """Whether the notebooks run in quick mode (anything but ``TORCHRT_QUICK=0``)."""
    env = os.environ if env is None else env
    return env.get(QUICK_ENV, "1").strip() != "0"


def _min_resolution(env: Mapping[str, str]) -> tuple[int, int] | None:
    text = env.get(FIGURE_MIN_RES_ENV, "").strip().lower()
    if not text:
        return None
    parts = text.split("x")
    if len(parts) != 2 or not all(p.isdigit() and int(p) > 0 for p in parts):
        raise ValueError(f"{FIGURE_MIN_RES_ENV} must be WIDTHxHEIGHT with positive integers, got {text!r}")
    return int(parts[0]), int(parts[1])


def figure_resolution(
    quick: tuple[int, int], full: tuple[int, int], env: Mapping[str, str] | None = None
) -> tuple[int, int]:
    """The ``(width, height)`` a notebook renders at: ``quick`` or ``full`` by the mode, scaled up to the least size.

    Example:
        >>> figure_resolution((32, 24), (128, 96), env={})
        (32, 24)
        >>> figure_resolution((32, 24), (128, 96), env={"TORCHRT_FIGURE_MIN_RES": "160x120"})
        (160, 120)
        >>> figure_resolution((48, 32), (160, 120), env={"TORCHRT_FIGURE_MIN_RES": "160x120"})
        (180, 120)

    Raises:
        ValueError: a malformed ``TORCHRT_FIGURE_MIN_RES``.
    """
    env = os.environ if env is None else env
    width, height = quick if quick_mode(env) else full
    least = _min_resolution(env)
    if least is None:
        return width, height
    scale = max(least[0] / width, least[1] / height, 1.0)
    return math.ceil(width * scale - 1e-9), math.ceil(height * scale - 1e-9)
