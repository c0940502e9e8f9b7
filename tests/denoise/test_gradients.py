"""History rejection from temporal gradients: no loss of history where nothing changes, less lag where it does."""

from __future__ import annotations

import pytest
import torch

from denoise.baselines import ASVGF, SVGF, TemporalOIDN
from denoise.gradients import gradient_alpha, history_rejection
from denoise.metrics import relmse


def _frame(t: int, switch: int, h: int = 32, w: int = 32, seed: int = 0) -> tuple[dict, torch.Tensor]:
    """A static view whose left half brightens five-fold at frame ``switch`` (a light switched on)."""
    light = torch.full((1, 3, h, w), 0.2)
    if t >= switch:
        light[..., : w // 2] = 1.0
    albedo = torch.full((1, 3, h, w), 0.6)
    g = torch.Generator().manual_seed(seed * 1000 + t)
    noise = -torch.log(torch.rand(1, 3, h, w, generator=g).clamp_min(1e-12))  # mean 1, 1-spp-like
    normal = torch.zeros(1, 3, h, w)
    normal[:, 2] = 1.0
    frame = {"color": albedo * light * noise, "albedo": albedo, "normal": normal,
             "depth": torch.full((1, 1, h, w), 3.0), "motion": torch.zeros(1, 2, h, w)}  # fmt: skip
    return frame, albedo * light


def test_rejection_is_zero_for_noise_and_large_for_change():
    g = torch.Generator().manual_seed(1)
    hist = torch.full((1, 1, 24, 24), 0.5)
    var = torch.full_like(hist, 0.25)  # per-sample std 0.5: 1-spp-like noise around 0.5
    noisy = 0.5 + 0.5 * torch.randn(1, 1, 24, 24, generator=g)
    assert float(history_rejection(noisy, hist, var).mean()) < 0.05
    assert float(history_rejection(noisy + 2.0, hist, var).mean()) > 0.6
    valid = torch.zeros_like(hist, dtype=torch.bool)
    assert float(history_rejection(noisy + 2.0, hist, var, valid).max()) == 0.0  # no history, nothing to reject
    torch.testing.assert_close(gradient_alpha(0.2, torch.tensor([0.0, 0.5, 1.0])), torch.tensor([0.2, 0.6, 1.0]))


def _errors(method, frames):
    method.reset()
    return [relmse(method(f), ref) for f, ref in frames]


def test_asvgf_lags_less_after_a_change_and_keeps_static_quality():
    switch = 10
    frames = [_frame(t, switch) for t in range(16)]
    svgf, asvgf = _errors(SVGF(), frames), _errors(ASVGF(), frames)
    after = slice(switch, switch + 4)
    assert sum(asvgf[after]) < 0.6 * sum(svgf[after]), (asvgf[after], svgf[after])
    before = slice(5, switch)
    assert sum(asvgf[before]) < 1.25 * sum(svgf[before])


def test_temporal_then_oidn_beats_oidn_per_frame():
    pytest.importorskip("pyoidn")
    from denoise.baselines import OIDN

    frames = [_frame(t, 100, h=48, w=48) for t in range(10)]
    ours, theirs = _errors(TemporalOIDN(), frames), _errors(OIDN(), frames)
    assert sum(ours[5:]) < sum(theirs[5:])
