"""Film statistics: equal to numpy's on random data across many passes, mergeable, stable, NaN-proof."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from torchrt.film import Film


def _passes(gen: torch.Generator, pixels: int, passes: int, scale: float = 1.0, offset: float = 0.0):
    """Random passes: each lane a random pixel (some pixels get nothing in a pass), a running sample index."""
    index = 0
    for _ in range(passes):
        n = int(torch.randint(1, 64, (1,), generator=gen))
        pix = torch.randint(0, pixels, (n,), generator=gen)
        vals = offset + scale * torch.randn(n, 3, generator=gen, dtype=torch.float64)
        yield pix, torch.arange(index, index + n), vals
        index += n


def test_mean_and_variance_equal_numpy_across_many_passes(gen: torch.Generator) -> None:
    film = Film(3, 4)
    all_pix, all_vals = [], []
    for pix, idx, vals in _passes(gen, 12, 40, scale=2.0, offset=0.5):
        film.add(pix, idx, vals)
        all_pix.append(pix)
        all_vals.append(vals)
    pix, vals = torch.cat(all_pix).numpy(), torch.cat(all_vals).numpy()
    for p in range(12):
        v = vals[pix == p]
        assert film.stats.count[p] == len(v)
        np.testing.assert_allclose(film.mean()[p].numpy(), v.mean(0), rtol=1e-12, atol=1e-12)
        if len(v) > 1:
            np.testing.assert_allclose(film.stats.variance()[p].numpy(), v.var(0, ddof=1), rtol=1e-10)
            np.testing.assert_allclose(film.variance_of_mean()[p].numpy(), v.var(0, ddof=1) / len(v), rtol=1e-10)


def test_merging_films_equals_one_film(gen: torch.Generator) -> None:
    a, b, both = Film(2, 3), Film(2, 3), Film(2, 3)
    for k, (pix, idx, vals) in enumerate(_passes(gen, 6, 20)):
        (a if k % 2 else b).add(pix, idx, vals)
        both.add(pix, idx, vals)
    merged = a.merge(b)
    torch.testing.assert_close(merged.mean(), both.mean(), rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(merged.variance_of_mean(), both.variance_of_mean(), rtol=1e-10, atol=1e-15)
    torch.testing.assert_close(merged.even.mean, both.even.mean, rtol=1e-12, atol=1e-12)


def test_bright_nearly_constant_pixels_keep_their_variance(gen: torch.Generator) -> None:
    """``sum x^2 - n mean^2`` cancels catastrophically at 1e7 +- 1e-3 in float32; the film does not."""
    film = Film(1, 1)
    vals = 1e7 + 1e-3 * torch.randn(1000, 3, generator=gen, dtype=torch.float64)
    for k in range(10):
        sl = slice(100 * k, 100 * (k + 1))
        film.add(torch.zeros(100, dtype=torch.int64), torch.arange(100 * k, 100 * (k + 1)), vals[sl])
    np.testing.assert_allclose(film.stats.variance()[0].numpy(), vals.numpy().var(0, ddof=1), rtol=1e-6)


def test_half_buffers_estimate_the_error_without_a_reference(gen: torch.Generator) -> None:
    """Gaussian samples with sigma 2, 16 per pixel: E[half-buffer error] = sigma^2 / 16 = 0.25."""
    pixels, spp = 4096, 16
    film = Film(64, 64)
    pix = torch.arange(pixels).repeat(spp)
    idx = torch.arange(spp).repeat_interleave(pixels)
    vals = 2.0 * torch.randn(pixels * spp, 3, generator=gen, dtype=torch.float64)
    film.add(pix, idx, vals)
    est = float(film.half_buffer_error().mean())
    true_sq_err = float((film.mean() ** 2).mean())  # the true mean is 0
    assert est == pytest.approx(0.25, rel=0.05) and true_sq_err == pytest.approx(0.25, rel=0.05)


def test_non_finite_samples_are_refused_and_nothing_is_merged() -> None:
    film = Film(1, 2, channels=1)
    film.add(torch.tensor([0]), torch.tensor([0]), torch.tensor([[1.0]]))
    with pytest.raises(ValueError, match="non-finite"):
        film.add(torch.tensor([0, 1]), torch.tensor([1, 0]), torch.tensor([[float("nan")], [2.0]]))
    assert film.stats.count.tolist() == [1.0, 0.0] and torch.isfinite(film.mean()).all()


def test_bad_shapes_are_named() -> None:
    film = Film(2, 2)
    with pytest.raises(ValueError, match=r"values must be \(N, 3\)"):
        film.add(torch.tensor([0]), torch.tensor([0]), torch.zeros(1, 2))
    with pytest.raises(ValueError, match=r"pixel indices must lie in \[0, 4\)"):
        film.add(torch.tensor([4]), torch.tensor([0]), torch.zeros(1, 3))
    with pytest.raises(ValueError, match="positive"):
        Film(2, 0)
