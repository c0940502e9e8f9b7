"""Pooled variance: constants stay, spikes spread within a surface but not across depth, normal or albedo edges.

And the study's correlation helper against numpy and scipy.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import stats

from torchrt.film.pooled import correlation, pooled_variance

H, W = 12, 16


def _flat(dtype: torch.dtype = torch.float64):
    """A flat, uniformly lit plane facing the camera: normal +z, depth 2, albedo 0.5."""
    normal = torch.zeros(1, 3, H, W, dtype=dtype)
    normal[:, 2] = 1.0
    return normal, torch.full((1, 1, H, W), 2.0, dtype=dtype), torch.full((1, 3, H, W), 0.5, dtype=dtype)


def _spike(y: int, x: int, channels: int = 1, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    v = torch.zeros(1, channels, H, W, dtype=dtype)
    v[:, :, y, x] = 1.0
    return v


def test_constant_variance_stays_constant(gen: torch.Generator, dtype: torch.dtype) -> None:
    """Whatever the guides (random normals, depths with background, albedos), a weighted mean of a constant."""
    normal = torch.randn(1, 3, H, W, generator=gen).to(dtype)
    depth = (1 + 5 * torch.rand(1, 1, H, W, generator=gen)).to(dtype)
    depth[..., :3, :4] = math.inf
    albedo = torch.rand(1, 3, H, W, generator=gen).to(dtype)
    v = torch.full((1, 2, H, W), 0.37, dtype=dtype)
    out = pooled_variance(v, normal, depth, albedo)
    assert out.shape == v.shape and out.dtype == dtype
    torch.testing.assert_close(out, v, rtol=1e-6 if dtype == torch.float32 else 1e-12, atol=0)


def test_spike_spreads_within_a_flat_region() -> None:
    """On identical features the kernel is a box: the spike is shared by the 25 pixels around it."""
    normal, depth, albedo = _flat()
    out = pooled_variance(_spike(6, 8), normal, depth, albedo, radius=2)[0, 0]
    torch.testing.assert_close(out[4:9, 6:11], torch.full((5, 5), 1 / 25, dtype=torch.float64))
    assert float(out.sum()) - float(out[4:9, 6:11].sum()) == 0
    corner = pooled_variance(_spike(0, 0), normal, depth, albedo, radius=2)[0, 0]  # 9 pixels in the image
    assert float(corner[0, 0]) == pytest.approx(1 / 9)


def test_spike_does_not_cross_a_depth_edge() -> None:
    normal, depth, albedo = _flat()
    depth[..., 8:] = 3.0  # 33% deeper on the right: 6.7 sigma
    out = pooled_variance(_spike(6, 7), normal, depth, albedo)[0, 0]
    assert float(out[:, 8:].max()) < 1e-9
    assert float(out[6, 6]) == pytest.approx(1 / 20)  # it did spread on its own side: 5x4 pixels left of the edge


def test_small_depth_changes_still_pool() -> None:
    """A slanted plane: 1% depth steps per pixel stay well within sigma_depth = 5%."""
    normal, _, albedo = _flat()
    depth = (2.0 * (1 + 0.01 * torch.arange(W, dtype=torch.float64))).expand(1, 1, H, W).contiguous()
    out = pooled_variance(_spike(6, 8), normal, depth, albedo)[0, 0]
    assert float(out[6, 10]) > 0.8 * float(out[6, 8])


def test_spike_does_not_cross_a_normal_edge() -> None:
    normal, depth, albedo = _flat()
    normal[:, :, :, 8:] = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)[:, None, None]  # a box's corner
    out = pooled_variance(_spike(6, 7), normal, depth, albedo)[0, 0]
    assert float(out[:, 8:].max()) < 1e-9 and float(out[6, 6]) == pytest.approx(1 / 20)
    normal[:, :, :, 8:] = torch.tensor([1.0, 0.0, 1.0], dtype=torch.float64)[:, None, None] / math.sqrt(2)
    crease = pooled_variance(_spike(6, 7), normal, depth, albedo)[0, 0]  # 45 deg: 1 - cos = 0.29, 2.9 sigma
    assert 0 < float(crease[6, 8]) < 0.05 * float(crease[6, 6])


def test_spike_does_not_cross_an_albedo_edge() -> None:
    normal, depth, albedo = _flat()
    albedo[..., 8:] = 0.1  # |0.4 (1, 1, 1)| = 0.69: 6.9 sigma
    out = pooled_variance(_spike(6, 7), normal, depth, albedo)[0, 0]
    assert float(out[:, 8:].max()) < 1e-9 and float(out[6, 6]) == pytest.approx(1 / 20)


def test_background_pools_only_with_background() -> None:
    """Infinite depth: no NaN; by default background keeps its own variance; on request it pools with background."""
    normal, depth, albedo = _flat()
    depth[..., 8:] = math.inf
    normal[..., 8:] = 0.0  # what a G-buffer stores for misses
    albedo[..., 8:] = 0.0
    own = pooled_variance(_spike(6, 9) + 0.5 * _spike(6, 6), normal, depth, albedo)[0, 0]
    assert float(own[6, 9]) == 1.0 and float(own[6, 10]) == 0.0 and float(own[6, 7]) == pytest.approx(0.5 / 15)
    out = pooled_variance(_spike(6, 9) + 0.5 * _spike(6, 6), normal, depth, albedo, pool_background=True)[0, 0]
    assert bool(torch.isfinite(out).all())
    assert float(out[6, 10]) == pytest.approx(1 / 25) and float(out[6, 8]) == pytest.approx(1 / 15)
    assert float(out[6, 7]) == pytest.approx(0.5 / 15)  # the surface sees only the surface spike
    only_bg = pooled_variance(_spike(6, 9), normal, depth, albedo, pool_background=True)[0, 0]
    only_surface = pooled_variance(_spike(6, 6), normal, depth, albedo, pool_background=True)[0, 0]
    assert float(only_bg[:, :8].abs().max()) == 0 and float(only_surface[:, 8:].abs().max()) == 0


def test_radius_zero_is_the_identity(gen: torch.Generator) -> None:
    normal, depth, albedo = _flat()
    v = torch.rand(1, 3, H, W, generator=gen, dtype=torch.float64)
    assert torch.equal(pooled_variance(v, normal, depth, albedo, radius=0), v)


def test_bad_inputs_are_named() -> None:
    normal, depth, albedo = _flat()
    v = torch.zeros(1, 1, H, W, dtype=torch.float64)
    with pytest.raises(ValueError, match=r"normal must be \(1, 3, H, W\)"):
        pooled_variance(v, normal[:, :2], depth, albedo)
    with pytest.raises(ValueError, match=r"depth must be \(1, 1, H, W\)"):
        pooled_variance(v, normal, depth[..., :-1], albedo)
    with pytest.raises(ValueError, match=r"albedo must be \(1, 3, H, W\)"):
        pooled_variance(v, normal, depth, albedo[0])
    with pytest.raises(ValueError, match=r"variance must be \(1, C, H, W\)"):
        pooled_variance(v[0], normal, depth, albedo)
    bad = v.clone()
    bad[0, 0, 1, 1] = math.nan
    with pytest.raises(ValueError, match="variance has non-finite"):
        pooled_variance(bad, normal, depth, albedo)
    with pytest.raises(ValueError, match="variance has negative"):
        pooled_variance(v - 1, normal, depth, albedo)
    for name, guides in (("normal", (normal, depth, albedo)), ("albedo", (albedo, depth, albedo))):
        g = [t.clone() for t in guides]
        g[0 if name == "normal" else 2][0, 0, 2, 2] = math.nan
        with pytest.raises(ValueError, match=f"{name} has non-finite"):
            pooled_variance(v, *g)
    nan_depth = depth.clone()
    nan_depth[0, 0, 0, 0] = math.nan
    with pytest.raises(ValueError, match="depth has NaN"):
        pooled_variance(v, normal, nan_depth, albedo)
    with pytest.raises(ValueError, match="radius must be an int >= 0"):
        pooled_variance(v, normal, depth, albedo, radius=-1)
    with pytest.raises(ValueError, match="sigma_depth must be > 0"):
        pooled_variance(v, normal, depth, albedo, sigma_depth=0.0)


def test_correlation_matches_numpy_and_scipy(gen: torch.Generator) -> None:
    a = torch.randn(1, 1, 20, 20, generator=gen, dtype=torch.float64)
    b = a + 0.5 * torch.randn(1, 1, 20, 20, generator=gen, dtype=torch.float64)
    assert correlation(a, b) == pytest.approx(np.corrcoef(a.flatten(), b.flatten())[0, 1], abs=1e-12)
    ties = torch.round(b * 2) / 2  # many ties: ranks must be averaged
    assert correlation(a, ties, "spearman") == pytest.approx(stats.spearmanr(a.flatten(), ties.flatten())[0], abs=1e-12)
    # Spearman ignores monotone transforms, Pearson does not
    assert correlation(a, b.exp(), "spearman") == pytest.approx(correlation(a, b, "spearman"), abs=1e-12)
    mask = a > 0
    ref = np.corrcoef(a[mask], b[mask])[0, 1]
    assert correlation(a, b, mask=mask) == pytest.approx(ref, abs=1e-12)


def test_correlation_errors() -> None:
    x = torch.arange(5.0)
    with pytest.raises(ValueError, match="b is constant"):
        correlation(x, torch.ones(5))
    with pytest.raises(ValueError, match="as many elements"):
        correlation(x, torch.arange(4.0))
    with pytest.raises(ValueError, match="a has non-finite"):
        correlation(torch.tensor([1.0, math.nan, 2.0]), torch.arange(3.0))
    with pytest.raises(ValueError, match="unknown correlation 'kendall'"):
        correlation(x, x, "kendall")


def test_colour_term_keeps_a_bright_pixel_from_pooling_with_dark_ones() -> None:
    normal, depth, albedo = _flat()
    color = torch.full((1, 3, *depth.shape[2:]), 0.2)
    color[..., 6, 7] = 5.0  # the pixel that found the bright path
    plain = pooled_variance(_spike(6, 7), normal, depth, albedo)[0, 0]
    alike = pooled_variance(_spike(6, 7), normal, depth, albedo, color=color)[0, 0]
    assert float(alike[6, 7]) > 0.9 > float(plain[6, 7])
    assert float(alike[6, 8]) < 1e-3 < float(plain[6, 8])
    with pytest.raises(ValueError, match="color"):
        pooled_variance(_spike(6, 7), normal, depth, albedo, color=color[:, :2])
