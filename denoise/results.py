"""What an evaluation of the denoisers produces: per-method results, the per-frame metrics, their summary over seeds.

:func:`denoise.evaluate.evaluate` fills :class:`MethodResult` records, :func:`summarize` reduces
them over seeds, and :mod:`denoise.report` writes both: the script imports the report, and the
report needs only these, not the script.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import torch

__all__ = ["FRAME_METRICS", "MethodResult", "summarize"]

#: Metrics scored per frame; "flip" only where ``flip-evaluator`` is installed, "lag" with tracked pixels.
FRAME_METRICS = ("relmse", "psnr", "ssim", "flip", "lag")


@dataclass
class MethodResult:
    """What one method did over the sequence.

    Attributes:
        name: the method's registry name.
        per_frame: metric name -> one value per frame.
        seconds: wall-clock seconds per frame.
        temporal: ``all`` and ``after_warmup`` (mean absolute, :func:`denoise.metrics.temporal_error`), and with
            reference halves ``rms_all`` and ``rms_after_warmup`` (:func:`denoise.metrics.temporal_rms`).
        last: the method's output for the last frame (1,3,H,W), for the crops.
        params: the method's parameters, as stated in the report.
        outputs: every output frame when asked for (``keep_outputs``), else None.
    """

    name: str
    per_frame: dict[str, list[float]] = field(default_factory=dict)
    seconds: list[float] = field(default_factory=list)
    temporal: dict[str, float] = field(default_factory=dict)
    last: torch.Tensor | None = None
    params: dict[str, Any] = field(default_factory=dict)
    outputs: list[torch.Tensor] | None = None

    def mean(self, metric: str, start: int = 0) -> float:
        """Mean of ``metric`` over frames ``start ...`` (NaN when absent)."""
        values = [v for v in self.per_frame.get(metric, [])[start:] if not math.isnan(v)]
        return sum(values) / len(values) if values else math.nan


def summarize(per_seed: Sequence[Sequence[MethodResult]], warmup: int) -> dict[str, dict[str, tuple[float, float]]]:
    """Per method and metric, the mean and sample standard deviation over seeds of the after-warm-up values.

    Metrics: the per-frame ones (means over frames ``warmup ...``), ``temporal`` and ``temporal_rms`` (after the
    warm-up) and ``seconds`` (per frame, all frames). The spread is 0 for a single seed.
    """
    out: dict[str, dict[str, tuple[float, float]]] = {}
    for results in zip(*per_seed, strict=True):
        name = results[0].name
        values: dict[str, list[float]] = {}
        for r in results:
            for m in r.per_frame:
                values.setdefault(m, []).append(r.mean(m, warmup))
            for key, label in (("after_warmup", "temporal"), ("rms_after_warmup", "temporal_rms")):
                if key in r.temporal:
                    values.setdefault(label, []).append(r.temporal[key])
            values.setdefault("seconds", []).append(sum(r.seconds) / max(len(r.seconds), 1))
        stats = {}
        for m, raw in values.items():
            v = [x for x in raw if not math.isnan(x)]
            mean = sum(v) / len(v) if v else math.nan
            spread = math.sqrt(sum((x - mean) ** 2 for x in v) / (len(v) - 1)) if len(v) > 1 else 0.0
            stats[m] = (mean, spread)
        out[name] = stats
    return out
