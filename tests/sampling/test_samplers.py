from __future__ import annotations

import math

import pytest
import torch
from scipy import stats

from torchrt.sampling.samplers import SAMPLER_TYPES, Sampler


def make(name, spp=16, seed=0):
    return Sampler(name, spp=spp, seed=seed, width=64, height=64)  # 4096 pixels (zsobol needs the size)


@pytest.mark.parametrize("name", SAMPLER_TYPES)
def test_deterministic_progressive_and_in_range(name):
    s = make(name, spp=16, seed=3)
    pix = torch.arange(500)
    a = torch.stack([s.get_2d(pix, i, 4) for i in range(16)])
    perm = torch.randperm(500, generator=torch.Generator().manual_seed(0))
    b = torch.stack([s.get_2d(pix[perm], i, 4) for i in range(16)])
    assert torch.equal(a[:, perm], b)  # any lane order
    assert torch.equal(s.get_2d(pix, 7, 4), a[7])  # sample i alone equals sample i of a run (progressive)
    assert float(a.min()) >= 0.0 and float(a.max()) < 1.0 and a.dtype == torch.float32
    # another seed and another dimension pair are other, uncorrelated points (measured |r| <= 0.13 on 500 points,
    # whose standard error is 0.045)
    for other in (make(name, 16, seed=4).get_2d(pix, 0, 4), s.get_2d(pix, 0, 6)):
        assert not torch.equal(other, a[0])
        r = torch.corrcoef(torch.cat([other, a[0]], 1).T.double())
        assert float(r[0, 2].abs()) < 0.2 and float(r[1, 3].abs()) < 0.2, r


@pytest.mark.parametrize("name", SAMPLER_TYPES)
def test_uniform_over_pixels_and_dimensions(name):
    s = make(name, spp=16, seed=1)
    pix = torch.arange(4000)
    for dim in (0, 4, 12):
        pts = torch.cat([s.get_2d(pix, i, dim) for i in range(4)])
        cells = (pts[:, 0] * 10).long() * 10 + (pts[:, 1] * 10).long()
        counts = torch.bincount(cells, minlength=100).numpy()
        assert stats.chisquare(counts).pvalue > 0.001, (name, dim)


def _is_net(pts: torch.Tensor, m: int) -> bool:
    """Every elementary interval 2^a x 2^(m-a) holds exactly one of the 2^m points."""
    for a in range(m + 1):
        nx, ny = 2**a, 2 ** (m - a)
        cell = (pts[:, 0] * nx).long() * ny + (pts[:, 1] * ny).long()
        if not torch.equal(torch.bincount(cell, minlength=2**m), torch.ones(2**m, dtype=torch.int64)):
            return False
    return True


@pytest.mark.parametrize("name", ["sobol", "pmj02"])
@pytest.mark.parametrize("block", [0, 1, 5])
def test_sobol_elementary_intervals(name, block):
    # Lesson L6: 32 consecutive samples (an aligned block) of one pixel form a (0,5,2)-net:
    # every elementary interval 1x32, 2x16, 4x8, 8x4, 16x2, 32x1 holds exactly one point.
    s = Sampler(name, spp=32, seed=9)
    pix = torch.tensor([12345])
    pts = torch.cat([s.get_2d(pix, block * 32 + i, 8) for i in range(32)]).double()
    for a in range(6):
        nx, ny = 2**a, 2 ** (5 - a)
        cell = (pts[:, 0] * nx).long() * ny + (pts[:, 1] * ny).long()
        assert torch.equal(torch.bincount(cell, minlength=32), torch.ones(32, dtype=torch.int64)), (nx, ny)


def test_stratified_one_sample_per_stratum():
    s = Sampler("stratified", spp=12, seed=2)  # a 3 x 4 grid
    pix = torch.arange(50)
    pts = torch.stack([s.get_2d(pix, i, 2) for i in range(12)])  # (12, 50, 2)
    cell = (pts[..., 0] * 3).long() * 4 + (pts[..., 1] * 4).long()
    for p in range(50):
        assert sorted(cell[:, p].tolist()) == list(range(12))


def test_low_discrepancy_lowers_error_l5_direction():
    # A smooth 2D integrand with a known integral, 16 spp per pixel over 2000 pixels.
    def f(p):
        return torch.exp(-((p[:, 0] - 0.3) ** 2 + (p[:, 1] - 0.6) ** 2) * 4)

    exact = math.pi / 4 * (math.erf(1.4) + math.erf(0.6)) * (math.erf(1.2) + math.erf(0.8)) / 4
    pix = torch.arange(2000)
    mse = {}
    for name in SAMPLER_TYPES:
        s = make(name, spp=16, seed=5)
        est = torch.stack([f(s.get_2d(pix, i, 4).double()) for i in range(16)]).mean(0)
        mse[name] = float(((est - exact) ** 2).mean())
    for name in ("stratified", "halton", "sobol", "pmj02"):
        assert mse[name] < 0.5 * mse["independent"], mse
    assert mse["sobol"] < mse["independent"] / 10, mse


def test_errors_and_warnings():
    with pytest.raises(ValueError, match="available: independent, stratified, halton, sobol, pmj02, zsobol"):
        Sampler("pmj03")
    with pytest.raises(ValueError, match="spp must be >= 1"):
        Sampler("stratified", spp=0)
    with pytest.warns(UserWarning, match="not a power of two"):
        Sampler("sobol", spp=12)


@pytest.mark.parametrize("name", ["sobol", "pmj02"])
def test_nets_from_4_to_1024_points(name):
    s = Sampler(name, spp=1024, seed=4)
    pix = torch.tensor([77])
    pts = torch.cat([s.get_2d(pix, i, 2) for i in range(1024)]).double()
    for m in range(2, 11):
        if name == "pmj02":
            assert _is_net(pts[: 2**m], m), m  # every prefix of 2^m points (progressive)
        elif m < 10:
            assert _is_net(pts[2**m : 2 ** (m + 1)], m), m  # aligned blocks (the index is shuffled)
        else:
            assert _is_net(pts, m)


def test_pmj02_prefixes_progressively_stratified():
    # Between powers of two the points fill new strata: the first n points occupy n distinct
    # cells of the 1D stratification into 2^ceil(log2 n) strata, in both coordinates.
    s = Sampler("pmj02", spp=64, seed=6)
    pix = torch.tensor([3])
    pts = torch.cat([s.get_2d(pix, i, 0) for i in range(64)]).double()
    for n in range(2, 65):
        strata = 2 ** math.ceil(math.log2(n))
        for c in range(2):
            cells = (pts[:n, c] * strata).long()
            assert len(set(cells.tolist())) == n, (n, c)


def test_independent_is_not_a_net():
    s = Sampler("independent", spp=32, seed=9)
    pts = torch.cat([s.get_2d(torch.tensor([1]), i, 8) for i in range(32)]).double()
    assert not _is_net(pts, 5)


def test_zsobol_needs_resolution():
    with pytest.raises(ValueError, match="needs the image width and height"):
        Sampler("zsobol", spp=4)


def _rmse_slope(name: str, f, exact: float) -> float:
    spps = [4, 8, 16, 32, 64, 128, 256]
    pix = torch.arange(300)  # 300 pixels = 300 independent scrambles
    s = make(name, spp=256, seed=8)
    pts = torch.stack([s.get_2d(pix, i, 6).double() for i in range(256)])  # (256, 300, 2)
    vals = f(pts.reshape(-1, 2)).reshape(256, 300)
    rmse = [float(((vals[:n].mean(0) - exact) ** 2).mean().sqrt()) for n in spps]
    x = torch.log(torch.tensor(spps, dtype=torch.float64))
    y = torch.log(torch.tensor(rmse, dtype=torch.float64))
    x = x - x.mean()
    return float((x * (y - y.mean())).sum() / (x * x).sum())


SMOOTH = (lambda p: torch.exp(-((p[:, 0] - 0.3) ** 2 + (p[:, 1] - 0.6) ** 2) * 4),
          math.pi / 4 * (math.erf(1.4) + math.erf(0.6)) * (math.erf(1.2) + math.erf(0.8)) / 4)  # fmt: skip
DISK = (lambda p: (((p[:, 0] - 0.5) ** 2 + (p[:, 1] - 0.5) ** 2) < 0.16).double(), math.pi * 0.16)


@pytest.mark.parametrize(("integrand", "steeper"), [(SMOOTH, -0.8), (DISK, -0.62)], ids=["smooth", "discontinuous"])
def test_convergence_slopes(integrand, steeper):
    # Independent samples converge as N^-1/2; Owen-scrambled (0,2) points clearly faster
    # (about N^-1 and beyond on smooth integrands, N^-3/4 on a discontinuity).
    f, exact = integrand
    assert -0.6 < _rmse_slope("independent", f, exact) < -0.4
    for name in ("sobol", "pmj02"):
        assert _rmse_slope(name, f, exact) < steeper, name


@pytest.mark.parametrize("name", SAMPLER_TYPES)
def test_get_pairs_equals_get_2d(name):
    """A bounce's dimensions drawn at once are the pairs ``get_2d`` gives, bit for bit."""
    s = Sampler(name, spp=16, seed=7, width=40, height=30)
    pixel = torch.arange(1200) * 3 % 1200
    index = torch.arange(1200) % 23
    block = s.get_pairs(pixel, index, 6, 4)
    assert block.shape == (1200, 8)
    for k in range(4):
        assert torch.equal(block[:, 2 * k : 2 * k + 2], s.get_2d(pixel, index, 6 + 2 * k))


def test_sobol_and_bit_reversal_equal_their_definitions():
    """The byte-table GF(2) products against the bit-by-bit definitions, over random 32-bit values."""
    from torchrt.sampling import lowdiscrepancy as ld

    columns = [1 << 31]  # Sobol's second dimension: rows of Pascal's triangle mod 2
    for _ in range(31):
        columns.append(columns[-1] ^ (columns[-1] >> 1))
    i = torch.randint(0, 1 << 32, (20_000,), generator=torch.Generator().manual_seed(5), dtype=torch.int64)
    rev = torch.zeros_like(i)
    pascal = torch.zeros_like(i)
    for k in range(32):
        bit = (i >> k) & 1
        rev |= bit << (31 - k)
        pascal ^= bit * columns[k]
    x, y = ld.sobol_2d(i)
    assert torch.equal(ld.reverse_bits32(i), rev) and torch.equal(x, rev) and torch.equal(y, pascal)
