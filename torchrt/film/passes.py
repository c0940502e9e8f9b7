"""The pass loops of a render: uniform sampling, and adaptive sampling by quality or by budget.

Each pass asks the shader for ``n[p]`` more samples of every pixel ``p`` (continuing each
pixel's sample indices), merges them into the :class:`~torchrt.film.accumulator.Accumulator`,
lets the checkpointer save if it is time, and reports the pass to the callback. How many
samples a pass takes comes from :mod:`torchrt.film.adaptive` (lesson L10).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch

from torchrt.film.accumulator import Accumulator, PassInfo, Shader, report_pass
from torchrt.film.adaptive import AdaptiveOptions, plan_budget, plan_quality
from torchrt.film.checkpoint import Checkpointer

__all__ = ["run_adaptive", "run_uniform"]


def run_uniform(
    acc: Accumulator, shade: Shader, spp: int, batch_lanes: int, bar: Any,
    callback: Callable[[PassInfo], None] | None, size: tuple[int, int], saver: Checkpointer,
) -> None:  # fmt: skip
    """Take every pixel from the samples it has (a resumed render) to ``spp``, in passes of whole ranks.

    Args:
        acc: the accumulator.
        shade: the per-lane shader.
        spp: samples per pixel at the end.
        batch_lanes: lanes traced together (a pass holds ``batch_lanes // pixels`` ranks).
        bar: a progress bar (``update(n)``) or None.
        callback: called with each pass's :class:`~torchrt.film.accumulator.PassInfo`.
        size: ``(height, width)``.
        saver: the checkpointer.
    """
    num = acc.num
    per_batch = max(1, min(int(spp), batch_lanes // num))
    for s0 in range(int(acc.count.min()), int(spp), per_batch):
        n = torch.full((num,), min(per_batch, int(spp) - s0), dtype=torch.int64, device=acc.device)
        acc.run_pass(shade, n, batch_lanes, bar)
        saver.tick()
        report_pass(callback, acc, *size, n > 0)


def run_adaptive(
    acc: Accumulator, shade: Shader, opts: AdaptiveOptions, spp: int, batch_lanes: int, bar: Any,
    callback: Callable[[PassInfo], None] | None, size: tuple[int, int], saver: Checkpointer,
) -> None:  # fmt: skip
    """Adaptive sampling: until every pixel is below the target (quality), or ``spp x pixels`` samples (budget).

    Arguments as :func:`run_uniform`, plus the :class:`~torchrt.film.adaptive.AdaptiveOptions`.
    """
    device, num = acc.device, acc.num
    pooled_shape = size if opts.pooled else None
    if opts.mode == "quality":
        while True:
            n = plan_quality(acc.count, acc.error(pooled_shape), opts)
            if int(n.sum()) == 0:
                break
            acc.run_pass(shade, n, batch_lanes, bar)
            saver.tick()
            report_pass(callback, acc, *size, n > 0)
        return
    budget = spp * num
    first = min(opts.min_spp, spp)
    n = torch.full((num,), first, dtype=torch.int64, device=device)
    acc.run_pass(shade, n, batch_lanes, bar)
    report_pass(callback, acc, *size, n > 0)
    left = budget - first * num
    for k in range(opts.passes):
        share = left // (opts.passes - k)
        if share <= 0:
            continue
        n = plan_budget(acc.error(pooled_shape), share)
        acc.run_pass(shade, n, batch_lanes, bar)
        report_pass(callback, acc, *size, n > 0)
        left -= share
