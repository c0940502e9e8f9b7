"""History rejection from temporal gradients: how much of the accumulated history to drop, per pixel.

SVGF's moving average blends each frame into its reprojected history with weight ``alpha``; when the
shading under a pixel changes (a moving shadow, a light switched on, a glossy highlight sliding), the
history lags behind for about ``1 / alpha`` frames. A-SVGF (Schied, Peters and Dachsbacher 2018) measures
the change: it re-shades a sparse set of last frame's samples with last frame's random numbers at their
new positions, so that the difference ``delta = f_t - f_{t-1}`` is free of sampling noise, filters it,
normalises it, ``lambda = clamp(|delta| / max(f_t, f_{t-1}), 0, 1)``, and blends with
``alpha' = (1 - lambda) alpha + lambda``.

Here the renderer is not asked to re-shade anything: the change is estimated from the current 1-spp frame
against the reprojected history. Both are averaged over a ``(2r+1)^2`` window (the history is smooth; the
average brings the frame's noise down by the window's pixel count), and the expected magnitude of the noise
left in the window mean, ``k sqrt(Var(l) / n)`` with ``Var(l)`` the per-sample luminance variance that the
history's moments estimate, is subtracted before normalising::

    lambda = clamp((|box(l_t) - box(l_hist)| - k sqrt(box(Var l) / n)) / (max(box(l_t), box(l_hist)) + eps), 0, 1)

so that a static scene keeps ``lambda`` near 0 (no loss of history) while a change larger than the noise
rejects history in proportion. This is a noise-thresholded variant of A-SVGF's normalised gradient, not
its re-shaded gradient samples; the window replaces A-SVGF's 3x3 strata and its a-trous filtering of the
gradient.

References:
    C. Schied, C. Peters, C. Dachsbacher, "Gradient estimation for real-time adaptive temporal filtering",
    Proc. ACM Comput. Graph. Interact. Tech. 1(2) (HPG 2018), Sec. 4-5.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

__all__ = ["gradient_alpha", "history_rejection"]


def _box(x: torch.Tensor, radius: int) -> torch.Tensor:
    """Mean over the ``(2r+1)^2`` window inside the image (border windows average fewer pixels)."""
    k = 2 * radius + 1
    return F.avg_pool2d(x, k, stride=1, padding=radius, count_include_pad=False)


def history_rejection(
    lum: torch.Tensor,
    history_lum: torch.Tensor,
    variance: torch.Tensor,
    valid: torch.Tensor | None = None,
    radius: int = 2,
    k: float = 2.0,
    eps: float = 1e-3,
) -> torch.Tensor:
    """``(B, 1, H, W)`` rejection weight ``lambda`` in [0, 1] (see the module docstring for the formula).

    Args:
        lum: ``(B, 1, H, W)`` luminance of this frame's (demodulated) samples.
        history_lum: ``(B, 1, H, W)`` luminance of the reprojected history.
        variance: ``(B, 1, H, W)`` per-sample luminance variance (from the history's moments).
        valid: ``(B, 1, H, W)`` bool, pixels whose history exists (others get 0: nothing to reject).
        radius: window radius (2: 5x5).
        k: noise threshold in standard deviations of the window mean.
        eps: keeps the ratio finite on black pixels.

    Example:
        >>> l = torch.ones(1, 1, 8, 8)
        >>> history_rejection(l, l, torch.zeros_like(l)).max().item()  # no change: keep the history
        0.0
        >>> round(history_rejection(2 * l, l, torch.zeros_like(l)).min().item(), 3)  # doubled: reject half
        0.5
    """
    n = float((2 * radius + 1) ** 2)
    cur, hist = _box(lum, radius), _box(history_lum, radius)
    noise = k * (_box(variance.clamp_min(0.0), radius) / n).sqrt()
    lam = ((cur - hist).abs() - noise).clamp_min(0.0) / (torch.maximum(cur, hist).abs() + eps)
    lam = lam.clamp(0.0, 1.0)
    return lam if valid is None else torch.where(valid, lam, torch.zeros_like(lam))


def gradient_alpha(alpha: float, rejection: torch.Tensor) -> torch.Tensor:
    """A-SVGF's blend weight ``(1 - lambda) alpha + lambda`` per pixel."""
    return torch.lerp(torch.full_like(rejection, alpha), torch.ones_like(rejection), rejection)
