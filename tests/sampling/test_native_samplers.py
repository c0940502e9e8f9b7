"""The native samplers (csrc/samplers.h) equal the tensor samplers bit for bit, on every sampler."""

from __future__ import annotations

import pytest
import torch

from torchrt import native
from torchrt.sampling import native as native_samplers
from torchrt.sampling.samplers import SAMPLER_TYPES, Sampler

pytestmark = pytest.mark.skipif(not native.available(), reason="no C++ compiler: the tensor path is all there is")


#: (sampler, spp, seed): every sampler at 1 and 16 spp, large seeds, and a spp that is not a power of
#: two for the samplers that do not ask for one.
CASES = [
    (name, spp, seed)
    for name in SAMPLER_TYPES
    for spp, seed in ((1, 0), (16, 7), (6, 1000003 * 3 + 2), (64, (1 << 40) + 5))
    if not (name in ("sobol", "pmj02", "zsobol") and spp & (spp - 1))
]


@pytest.mark.parametrize(("name", "spp", "seed"), CASES)
def test_get_pairs_bits_equal_the_tensor_sampler(name, spp, seed):
    gen = torch.Generator().manual_seed(spp + seed % 97)
    width, height = 37, 23
    s = Sampler(name, spp=spp, seed=seed, width=width, height=height)
    n = 3000
    pixel = torch.randint(0, width * height, (n,), generator=gen)
    index = torch.randint(0, 4 * spp, (n,), generator=gen)
    for dim, count in ((0, 1), (4, 4), (20, 3), (101, 2)):
        want = s.get_pairs(pixel, index, dim, count)
        got = native_samplers.get_pairs(s, pixel, index, dim, count)
        assert got.dtype == want.dtype and got.shape == want.shape
        assert torch.equal(got, want), f"{name} dim {dim}: {int((got != want).sum())} values differ"


def test_large_pixel_indices_and_sample_indices():
    """Pixel indices beyond 2^32 and sample indices beyond 2^31 hash as the tensor code hashes them."""
    s = Sampler("independent", seed=3)
    pixel = torch.tensor([0, 1, (1 << 33) + 5, (1 << 40) + 123])
    index = torch.tensor([0, (1 << 31) + 9, 7, (1 << 35) + 1])
    assert torch.equal(native_samplers.get_pairs(s, pixel, index, 6, 2), s.get_pairs(pixel, index, 6, 2))
    for name in ("sobol", "halton"):
        t = Sampler(name, seed=5)
        assert torch.equal(native_samplers.get_pairs(t, pixel, index, 2, 2), t.get_pairs(pixel, index, 2, 2))


def test_bad_arguments_are_refused():
    s = Sampler("sobol")
    with pytest.raises(ValueError, match="dim must be"):
        native_samplers.get_pairs(s, torch.zeros(2, dtype=torch.int64), 0, -1, 1)
    with pytest.raises(ValueError, match=r"\(N,\) CPU pixel"):
        native_samplers.get_pairs(s, torch.zeros(2, 2, dtype=torch.int64), 0, 0, 1)
