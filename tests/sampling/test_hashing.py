from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import stats

from torchrt.sampling.hashing import hash_uniform, pcg_hash, pcg_hash_int

N = 100_000
P_MIN = 1e-3


def reference_pcg(v: int) -> int:
    """Jarzynski and Olano's pcg_hash on Python ints (uint32 arithmetic)."""
    m = 0xFFFFFFFF
    state = (v * 747796405 + 2891336453) & m
    word = (((state >> ((state >> 28) + 4)) ^ state) * 277803737) & m
    return ((word >> 22) ^ word) & m


def corr(a: torch.Tensor, b: torch.Tensor) -> float:
    return float(np.corrcoef(a.double().numpy(), b.double().numpy())[0, 1])


def test_pcg_hash_matches_reference() -> None:
    g = torch.Generator().manual_seed(0)
    xs = [0, 1, 2, 3, 12345, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFE, 0xFFFFFFFF]
    xs += torch.randint(0, 2**32, (200,), generator=g, dtype=torch.int64).tolist()
    got = pcg_hash(torch.tensor(xs, dtype=torch.int64)).tolist()
    assert got == [reference_pcg(x) for x in xs]


def test_pcg_hash_range_and_no_trivial_collisions() -> None:
    h = pcg_hash(torch.arange(N, dtype=torch.int64))
    assert h.dtype == torch.int64
    assert int(h.min()) >= 0 and int(h.max()) <= 0xFFFFFFFF
    assert h.unique().numel() == N  # PCG hash is a bijection on 32-bit values


def test_deterministic() -> None:
    pixel = torch.arange(1000)
    a = hash_uniform(pixel, 3, 5, seed=11)
    b = hash_uniform(pixel.clone(), 3, 5, seed=11)
    assert torch.equal(a, b)


def test_independent_of_batch_order_and_size() -> None:
    g = torch.Generator().manual_seed(1)
    pixel = torch.randint(0, 2**40, (5000,), generator=g)
    sample = torch.randint(0, 1 << 20, (5000,), generator=g)
    full = hash_uniform(pixel, sample, 2, seed=9)
    perm = torch.randperm(5000, generator=g)
    assert torch.equal(hash_uniform(pixel[perm], sample[perm], 2, seed=9), full[perm])
    assert torch.equal(hash_uniform(pixel[:17], sample[:17], 2, seed=9), full[:17])
    one = torch.stack([hash_uniform(pixel[i : i + 1], sample[i : i + 1], 2, seed=9)[0] for i in range(0, 5000, 499)])
    assert torch.equal(one, full[::499])


def test_scalar_sample_equals_broadcast_tensor() -> None:
    pixel = torch.arange(300)
    assert torch.equal(hash_uniform(pixel, 7, 1), hash_uniform(pixel, torch.full((300,), 7), 1))


def test_index_dtype_does_not_change_values() -> None:
    pixel = torch.arange(N)
    ref = hash_uniform(pixel, 4, 3, seed=2)
    assert torch.equal(hash_uniform(pixel.to(torch.int32), 4, 3, seed=2), ref)
    assert torch.equal(hash_uniform(pixel, torch.full((N,), 4, dtype=torch.int32), 3, seed=2), ref)
    assert torch.equal(hash_uniform(pixel.to(torch.int32), torch.full((N,), 4, dtype=torch.int32), 3, seed=2), ref)


@pytest.mark.parametrize(
    "pixel",
    [
        torch.arange(N),
        torch.arange(N) + (2**32 - N // 2),  # straddles the 32-bit boundary
        torch.arange(N) * 1_000_003 + 2**45,
    ],
)
def test_range_and_dtype(pixel: torch.Tensor) -> None:
    for sample, dim, seed in [(0, 0, 0), (2**31 + 5, 17, 123456789), (2**33, 2**30, -1)]:
        u = hash_uniform(pixel, sample, dim, seed)
        assert u.dtype == torch.float32
        assert u.shape == pixel.shape
        assert bool((u >= 0).all()) and bool((u < 1).all())
        # 24 bits of the hash: every value is a multiple of 2**-24
        assert torch.equal(u * 2**24, torch.floor(u * 2**24))


@pytest.mark.parametrize(
    ("other", "label"),
    [
        ({"sample": 0, "dim": 1, "seed": 0}, "dim"),
        ({"sample": 0, "dim": 0, "seed": 1}, "seed"),
        ({"sample": 1, "dim": 0, "seed": 0}, "sample"),
        ({"sample": 0, "dim": 2**20, "seed": 0}, "far dim"),
        ({"sample": 1, "dim": 1, "seed": 1}, "all"),
    ],
)
def test_streams_differ_and_are_uncorrelated(other: dict[str, int], label: str) -> None:
    pixel = torch.arange(N)
    a = hash_uniform(pixel, 0, 0, seed=0)
    b = hash_uniform(pixel, other["sample"], other["dim"], seed=other["seed"])
    # equal by chance with probability 2**-24 per lane
    assert float((a == b).double().mean()) < 1e-3, label
    # sd of the sample correlation is 1/sqrt(N) ~ 0.003
    assert abs(corr(a, b)) < 0.02, label


def test_neighbouring_pixels_and_samples_uncorrelated() -> None:
    u = hash_uniform(torch.arange(N + 1), 0, 0)
    assert abs(corr(u[:-1], u[1:])) < 0.02
    s = hash_uniform(torch.zeros(N + 1, dtype=torch.int64), torch.arange(N + 1), 0)
    assert abs(corr(s[:-1], s[1:])) < 0.02


def chi2_1d(u: torch.Tensor, bins: int = 100) -> float:
    counts = np.histogram(u.double().numpy(), bins=bins, range=(0.0, 1.0))[0]
    assert counts.sum() == u.numel()
    return float(stats.chisquare(counts).pvalue)


@pytest.mark.parametrize(
    ("pixel", "sample", "dim", "seed"),
    [
        (torch.arange(N), 0, 0, 0),
        (torch.arange(N), 5, 3, 7),
        (torch.arange(N) + 2**32, 0, 1, 0),
        (torch.zeros(N, dtype=torch.int64), torch.arange(N), 0, 0),  # along the sample axis
        (torch.full((N,), 42), torch.arange(N), 9, 3),
    ],
)
def test_uniform_chi_square(pixel: torch.Tensor, sample: torch.Tensor | int, dim: int, seed: int) -> None:
    u = hash_uniform(pixel, sample, dim, seed)
    assert chi2_1d(u) > P_MIN


def test_chi_square_detects_nonuniform() -> None:
    # guards the test above: a visibly skewed sample must fail it
    u = hash_uniform(torch.arange(N), 0, 0) ** 1.05
    assert chi2_1d(u) < P_MIN


@pytest.mark.parametrize(("seed", "sample"), [(0, 0), (3, 11)])
def test_2d_uniform_pairs(seed: int, sample: int) -> None:
    pixel = torch.arange(N)
    u0 = hash_uniform(pixel, sample, 0, seed).double().numpy()
    u1 = hash_uniform(pixel, sample, 1, seed).double().numpy()
    counts = np.histogram2d(u0, u1, bins=10, range=[[0.0, 1.0], [0.0, 1.0]])[0].ravel()
    assert counts.sum() == N
    assert float(stats.chisquare(counts).pvalue) > P_MIN


def test_list_of_dimensions_equals_one_call_each() -> None:
    pixel = torch.arange(500) * 2654435761 + (1 << 33)
    for sample in (torch.arange(500) * 7, 3):
        block = hash_uniform(pixel, sample, [2, 3, 9], seed=5)
        for j, d in enumerate((2, 3, 9)):
            assert torch.equal(block[:, j], hash_uniform(pixel, sample, d, seed=5))
    assert pcg_hash_int(12345) == int(pcg_hash(torch.tensor([12345]))[0])
