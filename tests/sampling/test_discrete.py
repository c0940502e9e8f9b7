from __future__ import annotations

import pytest
import torch
from scipy import stats

from torchrt.lights.selection import make_light_sampler
from torchrt.sampling.discrete import AliasTable, sample_discrete

W = torch.tensor([0.5, 0.0, 3.0, 1.5, 0.01, 2.0], dtype=torch.float64)


def _u(n, seed=0):
    return torch.rand(n, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)


def test_sample_discrete_pmf_chi2_and_remap():
    n = 200_000
    idx, pmf, rem = sample_discrete(W.expand(n, -1), _u(n))
    expected = (W / W.sum()).numpy() * n
    counts = torch.bincount(idx, minlength=len(W)).numpy()
    assert counts[1] == 0  # zero weight is never chosen
    keep = expected > 0
    assert stats.chisquare(counts[keep], expected[keep]).pvalue > 0.01
    torch.testing.assert_close(pmf, (W / W.sum())[idx])
    # The remapped uniform is uniform within every choice (KS test).
    for i in (0, 2, 3):
        assert stats.kstest(rem[idx == i].numpy(), "uniform").pvalue > 0.01
    bad, p0, _ = sample_discrete(torch.zeros(3, 4), torch.rand(3))
    assert bad.tolist() == [-1, -1, -1] and p0.tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("name", ["uniform", "power"])
def test_light_sampler_pmf_sums_and_matches_samples(name):
    ls = make_light_sampler(name, W)
    n = 200_000
    idx, pmf = ls.sample(_u(n, 1))
    all_pmf = ls.pmf(torch.arange(len(W)))
    assert float(all_pmf.sum()) == pytest.approx(1.0)
    torch.testing.assert_close(pmf, all_pmf[idx])  # sample's pmf equals pmf() (pbrt's PdfMethod test)
    counts = torch.bincount(idx, minlength=len(W)).numpy()
    expected = all_pmf.numpy() * n
    keep = expected > 0
    assert stats.chisquare(counts[keep], expected[keep]).pvalue > 0.01
    if name == "power":
        assert counts[1] == 0


def test_alias_table_errors():
    with pytest.raises(ValueError, match="sum to 0"):
        AliasTable.build(torch.zeros(3))
    with pytest.raises(ValueError, match="finite values >= 0"):
        AliasTable.build(torch.tensor([1.0, -1.0]))
    with pytest.raises(ValueError, match="available: uniform, power"):
        make_light_sampler("bvhh", W)
