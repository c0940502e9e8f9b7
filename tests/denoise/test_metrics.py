from __future__ import annotations

import math

import pytest
import torch

from denoise import flip, psnr, relmse, ssim, temporal_error, to_srgb


def _img(seed=0, shape=(2, 3, 16, 16)):
    return torch.rand(shape, generator=torch.Generator().manual_seed(seed))


def test_identical_images():
    ref = _img()
    assert relmse(ref, ref) == 0.0
    p = psnr(ref, ref)
    assert math.isinf(p) or p > 100
    assert ssim(ref, ref) > 0.9999


def test_relmse_formula():
    ref = torch.full((1, 3, 4, 4), 0.1)
    x = ref + 0.1
    # (0.1)^2 / (0.01 + 0.01) = 0.5
    assert abs(relmse(x, ref) - 0.5) < 1e-6
    assert abs(relmse(x, ref, eps=0.0) - 1.0) < 1e-5


def test_relmse_crop_and_trim():
    ref = torch.ones(1, 3, 10, 10)
    x = ref.clone()
    x[..., 0, :] = 3.0  # error only in the border row
    assert relmse(x, ref, crop=1) == 0.0
    assert relmse(x, ref) == pytest.approx(10 / 100 * 2.0**2 / (1.0 + 0.01))  # 10 of 100 pixels off by 2
    bright = ref.clone()
    bright[..., 5, 5] = 100.0  # a firefly in the reference
    y = ref.clone()
    assert relmse(y, bright, trim=0.01) == 0.0  # the brightest 1% (that pixel) left out
    assert relmse(y, bright) == pytest.approx(99.0**2 / (100.0**2 + 0.01) / 100)


def test_non_finite_and_shape_errors():
    ref = _img()
    bad = ref.clone()
    bad[0, 0, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        relmse(bad, ref)
    with pytest.raises(ValueError, match="one shape"):
        psnr(ref[:1], ref)
    with pytest.raises(ValueError, match="crop"):
        ssim(ref, ref, crop=8)
    with pytest.raises(ValueError, match="trim"):
        relmse(ref, ref, trim=1.0)


def test_psnr_and_ssim_order_noise_levels():
    ref = _img(1)
    g = torch.Generator().manual_seed(2)
    small = ref + 0.01 * torch.randn(ref.shape, generator=g)
    large = ref + 0.1 * torch.randn(ref.shape, generator=g)
    assert psnr(small, ref) > psnr(large, ref)
    assert ssim(small, ref) > ssim(large, ref)


def test_srgb_is_clipped():
    x = torch.tensor([-1.0, 0.0, 1.0, 5.0]).view(1, 1, 1, 4).expand(1, 3, 1, 4)
    assert to_srgb(x)[0, 0, 0].tolist() == pytest.approx([0.0, 0.0, 1.0, 1.0], abs=1e-6)


def test_temporal_error():
    refs = [_img(s, (1, 3, 8, 8)) * 0.5 for s in range(4)]
    assert temporal_error(refs, refs) == 0.0
    frozen = [refs[0]] * 4  # a result that never changes scores the reference's own change
    lum = [to_srgb(r).mul(torch.tensor([0.2126, 0.7152, 0.0722]).view(1, 3, 1, 1)).sum(1) for r in refs]
    expected = sum(float((lum[t] - lum[t - 1]).abs().mean()) for t in range(1, 4)) / 3
    assert temporal_error(frozen, refs) == pytest.approx(expected, rel=1e-5)
    flicker = [r + (0.2 if t % 2 else 0.0) for t, r in enumerate(refs)]
    assert temporal_error(flicker, refs) > 0.05
    with pytest.raises(ValueError, match="length"):
        temporal_error(refs[:1], refs[:1])


def test_flip():
    pytest.importorskip("flip_evaluator")
    ref = _img(3, (1, 3, 32, 32))
    assert flip(ref, ref) == pytest.approx(0.0, abs=1e-6)
    noisy = ref * -torch.log(torch.rand(ref.shape, generator=torch.Generator().manual_seed(4)))
    assert flip(noisy, ref) > flip(0.5 * (noisy + ref), ref) > 0.0
