"""The film stage: what a render does with its samples.

- :mod:`torchrt.film.statistics`: per-pixel float64 Welford statistics with even/odd halves (:class:`Film`);
- :mod:`torchrt.film.accumulator`: the colour film plus the G-buffer channels of a render, and its output;
- :mod:`torchrt.film.adaptive`: adaptive sampling by quality or by budget (lesson L10);
- :mod:`torchrt.film.passes`: the pass loops, uniform and adaptive;
- :mod:`torchrt.film.fireflies`: clamping, Zirr re-weighting and DeCoro rejection (lessons L14, L15);
- :mod:`torchrt.film.pooled`: variance pooled over feature-similar neighbours (lesson L11);
- :mod:`torchrt.film.checkpoint`: exact EXR checkpoints and resuming.
"""

from torchrt.film.accumulator import FIRST_SAMPLE, Accumulator, PassInfo, Shader, report_pass
from torchrt.film.adaptive import ADAPTIVE_MODES, AdaptiveOptions, plan_budget, plan_quality, tonemapped_error
from torchrt.film.checkpoint import Checkpointer, load_checkpoint, save_checkpoint
from torchrt.film.fireflies import CLAMP_MODES, CascadedFilm, DensityFilm, clamp_samples, reject_outliers
from torchrt.film.passes import run_adaptive, run_uniform
from torchrt.film.pooled import pooled_variance
from torchrt.film.statistics import Film, PixelStats

__all__ = [
    "ADAPTIVE_MODES", "CLAMP_MODES", "FIRST_SAMPLE", "Accumulator", "AdaptiveOptions", "CascadedFilm", "Checkpointer",
    "DensityFilm", "Film", "PassInfo", "PixelStats", "Shader", "clamp_samples", "load_checkpoint", "plan_budget",
    "plan_quality", "pooled_variance", "reject_outliers", "report_pass", "run_adaptive", "run_uniform",
    "save_checkpoint", "tonemapped_error",
]  # fmt: skip
