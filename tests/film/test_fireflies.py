"""Firefly handling: clamping keeps colour or channels, the cascades are exact, re-weighting helps and converges.

The outlier model of the re-weighting tests: per sample, with probability 0.999 a grey value
uniform in [0.9, 1.1] and with probability 0.001 a firefly uniform in [900, 1100], so the true
mean is 0.999 + 1.0 = 1.999 and the fireflies carry half of it (Zirr, Hanika and Dachsbacher 2018).
"""

from __future__ import annotations

import pytest
import torch

from torchrt.channels import luminance
from torchrt.film.fireflies import CascadedFilm, cascade_split, clamp_samples, reject_outliers

P_FIREFLY, FIREFLY = 1e-3, 1000.0
TRUE_MEAN = (1 - P_FIREFLY) * 1.0 + P_FIREFLY * FIREFLY
INLIER_MEAN = (1 - P_FIREFLY) * 1.0


def _outlier_film(gen: torch.Generator, width: int, height: int, spp: int) -> CascadedFilm:
    """A film of ``spp`` samples per pixel from the outlier model, added in passes of at most 256 spp."""
    film = CascadedFilm(height, width)
    p = width * height
    left = spp
    while left:
        s = min(left, 256)
        left -= s
        n = p * s
        inlier = 0.9 + 0.2 * torch.rand(n, generator=gen, dtype=torch.float64)
        firefly = FIREFLY * (0.9 + 0.2 * torch.rand(n, generator=gen, dtype=torch.float64))
        is_firefly = torch.rand(n, generator=gen, dtype=torch.float64) < P_FIREFLY
        v = torch.where(is_firefly, firefly, inlier)
        film.add(torch.arange(p).repeat(s), v[:, None].expand(n, 3))
    return film


# ---------------------------------------------------------------- clamping


def test_luminance_is_rec709() -> None:
    rgb = torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [2.0, 2.0, 2.0]], dtype=torch.float64)
    torch.testing.assert_close(luminance(rgb), torch.tensor([0.2126, 0.7152, 0.0722, 2.0], dtype=torch.float64))


def test_luminance_clamp_keeps_colour_and_accounts_for_energy(gen: torch.Generator) -> None:
    scale = torch.logspace(-2, 3, 500, dtype=torch.float64)[:, None]
    v = torch.rand(500, 3, generator=gen, dtype=torch.float64) * scale
    clamped, removed = clamp_samples(v, 3.0, "luminance")
    torch.testing.assert_close(clamped + removed, v, rtol=0, atol=1e-12)
    assert float(luminance(clamped).max()) <= 3.0 + 1e-12
    dim = luminance(v) <= 3.0
    assert torch.equal(clamped[dim], v[dim]) and bool((removed[dim] == 0).all())
    # the clamped colour is the same colour: a positive multiple of the original
    ratio = clamped[~dim] / v[~dim]
    torch.testing.assert_close(ratio, ratio[:, :1].expand_as(ratio), rtol=1e-12, atol=0)
    assert bool((ratio > 0).all() and (ratio < 1).all())


def test_channel_clamp_cuts_each_channel() -> None:
    v = torch.tensor([[10.0, 1.0, 0.5], [2.0, 4.0, 3.0]])
    clamped, removed = clamp_samples(v, 3.0, mode="channel")
    assert clamped.tolist() == [[3.0, 1.0, 0.5], [2.0, 3.0, 3.0]]
    assert removed.tolist() == [[7.0, 0.0, 0.0], [0.0, 1.0, 0.0]]


def test_clamp_arguments_are_checked() -> None:
    with pytest.raises(ValueError, match="unknown clamp mode 'max'"):
        clamp_samples(torch.ones(2, 3), 1.0, "max")
    with pytest.raises(ValueError, match="max_value must be > 0"):
        clamp_samples(torch.ones(2, 3), 0.0)
    with pytest.raises(ValueError, match=r"values must be \(\.\.\., 3\)"):
        clamp_samples(torch.ones(2, 4), 1.0)


# ---------------------------------------------------------------- cascades


def test_split_weights_match_the_paper_and_bound_each_cascade() -> None:
    """``w_j = (tau_j / L - 1/b) / (1 - 1/b)``; cascade ``i`` never gets more than ``tau_i`` of luminance."""
    lum = torch.logspace(-3, 6, 2000, dtype=torch.float64)
    j, w = cascade_split(lum, 8.0, 6, 1.0)
    tau = 8.0 ** j.double()
    inside = (lum > tau) & (lum < 8 * tau)
    torch.testing.assert_close(w[inside], (tau[inside] / lum[inside] - 1 / 8) / (7 / 8))
    assert bool((w[lum <= 1.0] == 1).all()) and bool((w[lum >= 8.0**5] == 0).all())
    assert bool((w * lum <= tau * (1 + 1e-12)).all())
    top = lum < 8.0**5  # above the top scale everything goes to the top cascade
    assert bool(((1 - w[top]) * lum[top] <= 8 * tau[top] * (1 + 1e-12)).all())


def test_cascades_sum_to_the_plain_sum(gen: torch.Generator) -> None:
    """Samples over ten decades (some beyond the top cascade), coloured, in several passes."""
    film = CascadedFilm(4, 5, base=8.0, count=6, min_value=0.5)
    total = torch.zeros(20, 3, dtype=torch.float64)
    for _ in range(5):
        n = 400
        pix = torch.randint(0, 20, (n,), generator=gen)
        mag = 10.0 ** (10 * torch.rand(n, 1, generator=gen, dtype=torch.float64) - 3)
        v = mag * torch.rand(n, 3, generator=gen, dtype=torch.float64)
        film.add(pix, v)
        total.index_add_(0, pix, v)
    torch.testing.assert_close(film.sums.sum(0), total, rtol=1e-9, atol=1e-9)
    assert float(film.sums[-1].abs().sum()) > 0 and bool((film.sums >= 0).all())


def test_smooth_images_are_left_alone(gen: torch.Generator) -> None:
    """No outliers: every cascade is reliable and the estimate is the plain mean."""
    film = CascadedFilm(16, 16)
    for _ in range(16):
        film.add(torch.arange(256), 0.2 + 3.0 * torch.rand(256, 3, generator=gen, dtype=torch.float64))
    plain = film.plain_mean()
    torch.testing.assert_close(film.estimate(), plain, rtol=1e-6, atol=0)
    bright = CascadedFilm(8, 8)  # a uniformly bright region (a light source) is not a firefly either
    for _ in range(4):
        level = 500 + 100 * torch.rand(64, generator=gen, dtype=torch.float64)
        bright.add(torch.arange(64), level[:, None].expand(64, 3))
    torch.testing.assert_close(bright.estimate(), bright.plain_mean(), rtol=1e-6, atol=0)


def test_reweighting_lowers_the_error_at_16_spp(gen: torch.Generator) -> None:
    """Measured (seed 1234): MSE 1.00 vs 55.5 (ratio 0.018); energy kept 0.54 of the plain mean, 0.50 of the truth."""
    film = _outlier_film(gen, 64, 64, 16)
    est, plain = film.estimate()[:, 0], film.plain_mean()[:, 0]
    mse_est, mse_plain = float(((est - TRUE_MEAN) ** 2).mean()), float(((plain - TRUE_MEAN) ** 2).mean())
    assert mse_est < 0.05 * mse_plain
    kept = float(est.sum() / plain.sum())
    assert 0.35 < kept < 0.7
    # what is removed is the fireflies' energy: the inliers' energy stays
    assert float(est.mean()) == pytest.approx(INLIER_MEAN, rel=0.02)


def test_fireflies_that_are_common_in_a_neighbourhood_are_kept(gen: torch.Generator) -> None:
    """A caustic: where a quarter of the samples are bright, they are trusted; elsewhere they are not."""
    film = CascadedFilm(16, 16)
    x = torch.arange(256) % 16
    p = torch.where(x < 8, 0.25, P_FIREFLY).repeat(16)
    bright = torch.rand(256 * 16, generator=gen, dtype=torch.float64) < p
    film.add(torch.arange(256).repeat(16), torch.where(bright, FIREFLY, 1.0)[:, None].expand(-1, 3))
    est, plain = film.estimate()[:, 0].view(16, 16), film.plain_mean()[:, 0].view(16, 16)
    assert float(est[:, 1:7].sum() / plain[:, 1:7].sum()) > 0.9
    assert float(est[:, 9:].sum() / plain[:, 9:].sum()) < 0.7


def test_reweighting_is_consistent(gen: torch.Generator) -> None:
    """The energy removed shrinks with the sample count; at 4096 spp the estimate is the plain mean.

    Measured (seed 1234): energy kept 0.50 at 16 spp, 0.82 at 1024 spp, 0.996 at 4096 spp.
    """
    kept = []
    for spp in (16, 1024, 4096):
        film = _outlier_film(gen, 8, 8, spp)
        est, plain = film.estimate()[:, 0], film.plain_mean()[:, 0]
        kept.append(float(est.sum() / plain.sum()))
    assert kept[0] < kept[1] < kept[2]
    assert kept[1] > 0.65 and kept[2] > 0.97
    assert float(est.mean()) == pytest.approx(TRUE_MEAN, rel=0.12)  # 64 pixels of 4096 spp: ~3% noise


def test_film_arguments_are_checked() -> None:
    film = CascadedFilm(2, 2)
    with pytest.raises(ValueError, match=r"values must be \(N, 3\)"):
        film.add(torch.tensor([0]), torch.zeros(1, 2))
    with pytest.raises(ValueError, match=r"pixel indices must lie in \[0, 4\)"):
        film.add(torch.tensor([4]), torch.zeros(1, 3))
    with pytest.raises(ValueError, match="non-finite"):
        film.add(torch.tensor([0, 1]), torch.tensor([[1.0, 1.0, 1.0], [float("inf"), 0.0, 0.0]]))
    assert float(film.samples.sum()) == 0
    with pytest.raises(ValueError, match="kappa must be > 0"):
        film.estimate(kappa=0.0)
    with pytest.raises(ValueError, match="base must be > 1"):
        CascadedFilm(2, 2, base=1.0)
    with pytest.raises(ValueError, match="count must be >= 2"):
        CascadedFilm(2, 2, count=1)


# ---------------------------------------------------------------- density-based rejection (DeCoro et al. 2010)


def test_isolated_fireflies_are_rejected_and_common_ones_kept(gen: torch.Generator) -> None:
    """Measured (seed 1234, 64x64 at 16 spp): 59 of 60 fireflies rejected, no inlier; MSE ratio 0.034."""
    p, spp = 64 * 64, 16
    n = p * spp
    pix = torch.arange(p).repeat(spp)
    inlier = 0.9 + 0.2 * torch.rand(n, generator=gen, dtype=torch.float64)
    is_firefly = torch.rand(n, generator=gen, dtype=torch.float64) < P_FIREFLY
    v = torch.where(is_firefly, FIREFLY, inlier)[:, None].expand(n, 3)
    keep = reject_outliers(pix, v, 64, 64)
    assert bool(keep[~is_firefly].all())
    assert int((~keep & is_firefly).sum()) >= 0.8 * int(is_firefly.sum())
    kept_mean = torch.zeros(p, dtype=torch.float64).index_add_(0, pix, v[:, 0] * keep) / spp
    plain = torch.zeros(p, dtype=torch.float64).index_add_(0, pix, v[:, 0]) / spp
    assert float(((kept_mean - TRUE_MEAN) ** 2).mean()) < 0.3 * float(((plain - TRUE_MEAN) ** 2).mean())
    # a caustic, where a quarter of the samples are bright, survives
    x = torch.arange(256).repeat(16) % 16
    bright = (torch.rand(256 * 16, generator=gen, dtype=torch.float64) < 0.25) & (x < 8)
    caustic = torch.where(bright, FIREFLY, 1.0)[:, None].expand(-1, 3)
    keep = reject_outliers(torch.arange(256).repeat(16), caustic, 16, 16)
    assert bool(keep.all())
    with pytest.raises(ValueError, match=r"pixel indices must lie in \[0, 4\)"):
        reject_outliers(torch.tensor([4]), torch.ones(1, 3), 2, 2)


def test_density_film_equals_rejecting_samples_then_averaging() -> None:
    """The streaming DensityFilm gives the mean of the samples reject_outliers keeps, added in any split."""
    from torchrt.film.fireflies import DensityFilm

    g = torch.Generator().manual_seed(0)
    w, h = 7, 5
    pix = torch.randint(0, w * h, (3000,), generator=g)
    v = torch.rand(3000, 3, generator=g, dtype=torch.float64) * 2
    v[torch.rand(3000, generator=g) < 0.02] *= 300
    keep = reject_outliers(pix, v, h, w)
    assert 0 < int((~keep).sum()) < 60
    count = torch.bincount(pix, minlength=w * h).clamp(min=1)[:, None]
    expected = torch.zeros(w * h, 3, dtype=torch.float64).index_add_(0, pix[keep], v[keep]) / count
    film = DensityFilm(h, w)
    film.add(pix[:1000], v[:1000])
    film.add(pix[1000:], v[1000:])
    assert torch.allclose(film.estimate(), expected, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="non-finite"):
        film.add(pix[:1], torch.full((1, 3), float("nan")))
    with pytest.raises(ValueError, match="pixel indices"):
        film.add(torch.tensor([w * h]), torch.ones(1, 3))
