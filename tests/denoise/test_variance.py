from __future__ import annotations

import torch

from denoise import (
    accumulate,
    estimate_variance,
    luminance,
    luminance_moments,
    make_guides,
    prefilter_variance,
    reproject,
    spatial_variance,
    temporal_variance,
)


def _flat_guides(h, w):
    n = torch.zeros(1, 3, h, w)
    n[:, 2] = 1.0
    return make_guides(torch.full((1, 1, h, w), 2.0), n)


def test_alpha_is_running_mean_then_floor():
    c0 = torch.zeros(1, 1, 1, 1)
    m = torch.zeros(1, 2, 1, 1)
    # history of length n blends the new value with weight max(1 / (n + 1), alpha)
    for n, expected in ((0, 1.0), (1, 0.5), (3, 0.25), (4, 0.2), (10, 0.2)):
        out, _, new_len = accumulate(torch.ones(1, 1, 1, 1), m, c0, m, torch.full((1, 1, 1, 1), float(n)))
        assert abs(out.item() - expected) < 1e-7
        assert new_len.item() == min(n + 1, 32)


def test_disoccluded_pixel_ignores_garbage_history():
    out, mom, n = accumulate(
        torch.ones(1, 3, 1, 1),
        torch.ones(1, 2, 1, 1),
        torch.full((1, 3, 1, 1), 1e30),
        torch.full((1, 2, 1, 1), 5.0),
        torch.zeros(1, 1, 1, 1),
    )
    assert torch.all(out == 1) and torch.all(mom == 1) and n.item() == 1


def test_temporal_accumulation_of_static_noisy_sequence_converges():
    h, w = 32, 32
    g = torch.Generator().manual_seed(0)
    truth = torch.full((1, 3, h, w), 0.5)
    z = torch.full((1, 1, h, w), 2.0)
    n = torch.zeros(1, 3, h, w)
    n[:, 2] = 1.0
    hist = hist_m = None
    length = torch.zeros(1, 1, h, w)
    errors = []
    for _ in range(12):
        noisy = truth * -torch.log(torch.rand(1, 3, h, w, generator=g))
        mom = luminance_moments(noisy)
        if hist is None:
            hc, hm = noisy, mom
        else:
            r = reproject(torch.cat([hist, hist_m], 1), length, torch.zeros(1, 2, h, w), z, n, z, n)
            hc, hm, length = r.history[:, :3], r.history[:, 3:], r.history_len
        hist, hist_m, length = accumulate(noisy, mom, hc, hm, length)
        errors.append(float(((hist - truth) ** 2).mean()))
    assert errors[1] < errors[0] and errors[3] < errors[1]
    # exponential moving average at alpha = 0.2: error variance alpha / (2 - alpha) = 1/9 of one frame's
    assert errors[-1] < 0.2 * errors[0]


def test_temporal_variance_of_moments_is_clamped():
    m = torch.tensor([[[[1.0]], [[0.5]]]])  # E[l^2] < E[l]^2 by rounding of an average
    assert temporal_variance(m).item() == 0.0


def test_spatial_variance_of_constant_is_zero_and_of_noise_positive():
    h, w = 16, 16
    g = _flat_guides(h, w)
    const = luminance_moments(torch.full((1, 3, h, w), 0.7))
    assert spatial_variance(const, g).abs().max() < 1e-6
    noise = torch.rand(1, 3, h, w, generator=torch.Generator().manual_seed(3))
    v = spatial_variance(luminance_moments(noise), g)
    lum = luminance(noise)
    assert torch.all(v >= 0) and abs(v.mean().item() - lum.var().item()) < 0.5 * lum.var().item()


def test_spatial_variance_does_not_mix_across_a_depth_edge():
    h, w = 8, 16
    z = torch.full((1, 1, h, w), 2.0)
    z[..., 8:] = 6.0
    n = torch.zeros(1, 3, h, w)
    n[:, 2] = 1.0
    lum = torch.zeros(1, 1, h, w)
    lum[..., 8:] = 10.0  # a bright far half: mixing would give a huge variance near the edge
    v = spatial_variance(torch.cat([lum, lum**2], 1), make_guides(z, n))
    assert v.max() < 1e-6


def test_estimate_variance_uses_spatial_only_for_short_history():
    h, w = 8, 8
    g = _flat_guides(h, w)
    lum = torch.rand(1, 1, h, w, generator=torch.Generator().manual_seed(4))
    m = torch.cat([lum, lum**2 + 0.25], 1)  # temporal variance 0.25 everywhere
    length = torch.full((1, 1, h, w), 10.0)
    length[..., :2, :] = 1.0
    v = estimate_variance(m, length, g)
    assert torch.allclose(v[..., 2:, :], torch.full_like(v[..., 2:, :], 0.25))
    assert not torch.allclose(v[..., :2, :], torch.full_like(v[..., :2, :], 0.25))


def test_prefilter_preserves_constants_and_mass():
    v = torch.full((1, 1, 5, 7), 3.0)
    torch.testing.assert_close(prefilter_variance(v), v)
    spike = torch.zeros(1, 1, 9, 9)
    spike[..., 4, 4] = 1.0
    assert abs(prefilter_variance(spike).sum().item() - 1.0) < 1e-6
