"""Lesson L17 of the study: the hybrid pipeline (EA SEED, PICA PICA; Schied et al. 2017).

One path per pixel plus a first-hit G-buffer is far too noisy to show; spatial filtering guided
by the G-buffer helps, and reusing the history through reprojection (temporal accumulation, then
SVGF's variance-guided a-trous filter) makes it usable. The lesson renders frames of the animated
room with torchrt at 1 spp and converged references, runs the methods of :mod:`denoise.baselines`
over the sequence, and reports their relMSE after the history has built up.

torchrt's study finds this lesson through the ``torchrt.lessons`` entry point (pyproject.toml),
so torchrt itself never imports this package.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

from denoise.evaluate import evaluate

if TYPE_CHECKING:
    from torchrt.study import LessonResult

__all__ = ["lesson_l17"]

#: The animated scene of the lesson, relative to the project root (or an absolute path).
SCENE = Path(__file__).resolve().parents[1] / "scenes" / "animated_room.json"


def lesson_l17(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L17: 1 spp vs temporal accumulation vs a-trous vs SVGF, relMSE against references after 8 frames."""
    import torchrt
    from torchrt.study import LessonResult

    t0 = time.perf_counter()
    res, frames, ref_spp = ((48, 32), 12, 32) if quick else ((160, 120), 24, 512)
    warmup = 8
    cache = Path(cache_dir) if cache_dir is not None else Path.home() / ".cache" / "torchrt" / "references"
    seq = torchrt.render_sequence(SCENE, range(frames), spp=1, reference_spp=ref_spp, cache_dir=cache / "l17",
                                  overrides={"resolution": list(res)}, progress=False, max_depth=3)  # fmt: skip
    assert seq.references is not None
    methods = ["noisy", "temporal", "atrous", "svgf"]
    results = {r.name: r for r in evaluate([dict(o.items()) for o in seq.outputs], seq.references, methods,
                                           warmup=warmup, progress=False)}  # fmt: skip
    err = {m: results[m].mean("relmse", warmup) for m in methods}
    fig = (f"relMSE after {warmup} frames: 1 spp {err['noisy']:.3f}, temporal {err['temporal']:.3f}, "
           f"a-trous {err['atrous']:.3f}, SVGF {err['svgf']:.3f} ({err['noisy'] / err['svgf']:.1f}x below 1 spp)")
    agrees = err["svgf"] < 0.5 * err["noisy"] and err["svgf"] < err["atrous"]
    numbers = {f"relmse_{m}": v for m, v in err.items()}
    return LessonResult("L17", f"animated_room, {res[0]}x{res[1]}, 1 spp, {frames} frames, references {ref_spp} spp",
                        "1 spp is noisy; filtering with reprojection makes it usable", fig, agrees, numbers,
                        time.perf_counter() - t0, res[0] * res[1] * frames * (1 + ref_spp) * 4)  # fmt: skip
