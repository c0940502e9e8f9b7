"""Adaptive sampling: spend the samples where the estimated error is (lesson L10).

Both modes look at the error of each pixel's mean *after tone mapping*, since that is what the
eye sees: with ``t(x) = x / (1 + x)`` (Reinhard) and the delta method,
``Var[t(X)] ~ t'(m)^2 Var[X]``, and the per-pixel error is the relative variance
``Var[t] / (t(m)^2 + eps)`` averaged over channels (:func:`tonemapped_error`).

* Quality driven (``mode="quality"``): every pixel takes ``min_spp`` samples; then, pass by
  pass, pixels whose error is above ``target`` take ``step`` more, up to ``max_spp``.
* Budget driven (``mode="budget"``): ``spp x pixels`` samples in total, exactly. ``min_spp``
  per pixel first; the rest is given out over ``passes`` passes in proportion to the square
  root of the error estimate, with a floor (:func:`plan_budget`; largest-remainder rounding, so
  each pass spends its share exactly).

Extra samples continue each pixel's sampler sequence (sample indices ``count, count + 1, ...``),
so a pixel's samples, and the film built from them in index order, do not depend on how the
passes were cut (docs/architecture.md, randomness).

References:
    M. Pharr, "Adopting lessons from offline ray tracing..." (2018), adaptive sampling;
    M. Zwicker et al., "Recent advances in adaptive sampling and reconstruction for Monte Carlo
    rendering", Computer Graphics Forum 34(2), 2015.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = ["ADAPTIVE_MODES", "AdaptiveOptions", "plan_budget", "plan_quality", "tonemapped_error"]

ADAPTIVE_MODES = ("quality", "budget")


@dataclass(frozen=True)
class AdaptiveOptions:
    """Settings of adaptive sampling.

    Attributes:
        mode: ``"quality"`` or ``"budget"``.
        target: quality mode: the tone-mapped relative variance at which a pixel stops.
        min_spp: samples every pixel takes first (>= 2, so that a variance exists).
        max_spp: quality mode: most samples a pixel may take.
        step: quality mode: samples an active pixel takes per pass.
        passes: budget mode: passes after the first over which the rest is given out.
        eps: the ``eps`` of the relative error.
        pooled: estimate each pixel's variance from its feature-similar neighbourhood
            (:func:`torchrt.film.pooled.pooled_variance`) before deciding (lesson L11).
    """

    mode: str = "quality"
    target: float = 1e-3
    min_spp: int = 4
    max_spp: int = 1024
    step: int = 4
    passes: int = 4
    eps: float = 1e-2
    pooled: bool = False

    def __post_init__(self) -> None:
        if self.mode not in ADAPTIVE_MODES:
            raise ValueError(f"unknown adaptive mode {self.mode!r}; available: {', '.join(ADAPTIVE_MODES)}")
        if self.min_spp < 2 or self.max_spp < self.min_spp or self.step < 1 or self.passes < 1:
            raise ValueError(
                f"adaptive sampling needs 2 <= min_spp <= max_spp, step >= 1, passes >= 1; got min_spp "
                f"{self.min_spp}, max_spp {self.max_spp}, step {self.step}, passes {self.passes}"
            )
        if not self.target > 0 or not self.eps > 0:
            raise ValueError(f"target and eps must be > 0, got {self.target}, {self.eps}")


def tonemapped_error(mean: torch.Tensor, variance_of_mean: torch.Tensor, eps: float = 1e-2) -> torch.Tensor:
    """(P,) relative variance of each pixel's mean after Reinhard tone mapping, averaged over channels.

    Args:
        mean: (P,C) pixel means (linear radiance, >= 0).
        variance_of_mean: (P,C) variances of those means.
        eps: added to ``t(mean)^2`` so that black pixels do not divide by zero.
    """
    m = mean.clamp(min=0.0)
    t = m / (1.0 + m)
    dt = 1.0 / (1.0 + m) ** 2
    return (variance_of_mean * dt * dt / (t * t + eps)).mean(1)


def plan_quality(count: torch.Tensor, error: torch.Tensor, options: AdaptiveOptions) -> torch.Tensor:
    """(P,) int64 samples each pixel takes in the next quality-driven pass (0: the pixel is done)."""
    active = (count < options.max_spp) & ((count < options.min_spp) | (error > options.target))
    room = (options.max_spp - count).clamp(min=0)
    want = torch.where(count < options.min_spp, options.min_spp - count, torch.full_like(count, options.step))
    return torch.where(active, torch.minimum(want, room), torch.zeros_like(count)).long()


def plan_budget(error: torch.Tensor, budget: int, floor: float = 0.25) -> torch.Tensor:
    """(P,) int64 samples in proportion to ``sqrt(error) + floor * mean(sqrt(error))``, summing to ``budget`` exactly.

    With ``error_i = v_i / n_i`` (a variance per sample over the sample count), the allocation
    minimising ``sum v_i / n_i`` for a fixed ``sum n_i`` is ``n_i ~ sqrt(v_i)`` (a Lagrange
    multiplier), so samples follow the square root of the estimated error, not the error itself.
    The floor keeps giving samples to pixels whose few-sample estimate is (wrongly) near zero:
    a pixel that has not yet found a bright path looks converged (lessons L9, L11). Rounding is
    by largest remainder; all-zero errors share the budget evenly.
    """
    if budget <= 0:
        return torch.zeros(error.shape, dtype=torch.int64, device=error.device)
    w = error.double().clamp(min=0.0).nan_to_num(0.0).sqrt()
    w = w + floor * w.mean()
    if float(w.sum()) <= 0:
        w = torch.ones_like(w)
    share = w / w.sum() * budget
    base = share.floor().long()
    left = budget - int(base.sum())
    if left > 0:
        # Ties broken by pixel index (stable sort): deterministic.
        order = torch.sort(share - base, descending=True, stable=True).indices[:left]
        base[order] += 1
    return base
