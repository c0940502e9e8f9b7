"""The lessons by id, the lessons other packages register, running a selection, and the table."""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

from torchrt.study.budget import lesson_l9, lesson_l10, lesson_l11
from torchrt.study.core import LessonResult
from torchrt.study.defences import lesson_l14, lesson_l15, lesson_l16
from torchrt.study.patterns import lesson_l5, lesson_l6, lesson_l7, lesson_l8, lesson_l13
from torchrt.study.rays import lesson_l1, lesson_l2, lesson_l3, lesson_l4, lesson_l12, lesson_l18

__all__ = ["LESSONS", "PLUGIN_GROUP", "all_lessons", "format_table", "run_study", "to_json"]


#: torchrt's own lessons by id (L17, the hybrid pipeline, comes from ``denoise``: :data:`PLUGIN_GROUP`).
LESSONS: dict[str, Callable[..., LessonResult]] = {
    "L1": lesson_l1, "L2": lesson_l2, "L3": lesson_l3, "L4": lesson_l4, "L5": lesson_l5, "L6": lesson_l6,
    "L7": lesson_l7, "L8": lesson_l8, "L9": lesson_l9, "L10": lesson_l10, "L11": lesson_l11, "L12": lesson_l12,
    "L13": lesson_l13, "L14": lesson_l14, "L15": lesson_l15, "L16": lesson_l16, "L18": lesson_l18,
}  # fmt: skip


#: Entry-point group of lessons that live in other packages (``denoise`` provides L17, the hybrid
#: pipeline): torchrt never imports ``denoise``; the study finds it through its package metadata.
PLUGIN_GROUP = "torchrt.lessons"


def all_lessons() -> dict[str, Callable[..., LessonResult]]:
    """:data:`LESSONS` plus the lessons installed packages register under :data:`PLUGIN_GROUP`, in lesson order."""
    from importlib.metadata import entry_points

    found = dict(LESSONS)
    for ep in entry_points(group=PLUGIN_GROUP):
        try:
            found[ep.name] = ep.load()
        except ImportError as exc:  # an optional package missing its dependencies: leave its lesson out
            warnings.warn(f"lesson {ep.name} ({ep.value}) is not available: {exc}", stacklevel=2)
    return dict(sorted(found.items(), key=lambda kv: int(kv[0][1:])))


def run_study(
    lessons: list[str] | None = None,
    quick: bool = False,
    cache_dir: Path | None = None,
    progress: bool = False,
    out_dir: Path | None = None,
) -> list[LessonResult]:
    """Run the selected lessons (default: all of :func:`all_lessons`).

    Raises:
        ValueError: an unknown lesson id (the message lists the available ones).
    """
    available = all_lessons()
    names = lessons or list(available)
    unknown = [n for n in names if n not in available]
    if unknown:
        raise ValueError(f"unknown lesson {unknown[0]!r}; available: {', '.join(available)}")
    results = []
    for name in names:
        if progress:
            print(f"running {name} ...", flush=True)
        kwargs = {"out_dir": out_dir} if name == "L7" else {}
        results.append(available[name](quick=quick, cache_dir=cache_dir, **kwargs))
    return results


def format_table(results: list[LessonResult]) -> str:
    """The reproduction table in markdown."""
    rows = [
        "| lesson | scene | seed figure | torchrt figure | direction agrees | time s |",
        "|---|---|---|---|---|---:|",
    ]
    for r in results:
        note = f" ({r.note})" if r.note else ""
        rows.append(f"| {r.lesson} | {r.scene} | {r.seed_figure} | {r.torchrt_figure}{note} | "
                    f"{'yes' if r.agrees else 'NO'} | {r.seconds:.1f} |")  # fmt: skip
    return "\n".join(rows)


def to_json(results: list[LessonResult]) -> str:
    """The results as JSON."""
    return json.dumps([asdict(r) for r in results], indent=1)
