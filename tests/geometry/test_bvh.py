from __future__ import annotations

import pytest
import torch

from torchrt.geometry.bvh import build_bvh


def _check_invariants(bvh, lo, hi, leaf_size):
    first, count, bounds = bvh.first, bvh.count, bvh.bounds
    # Every primitive appears in exactly one leaf slot.
    assert sorted(bvh.order.tolist()) == list(range(lo.shape[0]))
    leaves = (count > 0).nonzero().flatten()
    covered = torch.zeros(lo.shape[0], dtype=torch.int64)
    for i in leaves.tolist():
        slots = bvh.order[first[i] : first[i] + count[i]]
        covered[slots] += 1
        # A leaf's box contains its primitives.
        assert bool((bounds[i, :3] <= lo[slots]).all()) and bool((bounds[i, 3:] >= hi[slots]).all())
    assert bool((covered == 1).all())
    assert int(count.max()) <= leaf_size
    # An internal node's box contains both children's boxes.
    inner = (count == 0).nonzero().flatten()
    if inner.numel():
        c = first[inner]
        assert bool((bounds[inner, None, :3] <= bounds[torch.stack([c, c + 1], 1), :3]).all())
        assert bool((bounds[inner, None, 3:] >= bounds[torch.stack([c, c + 1], 1), 3:]).all())


@pytest.mark.parametrize("leaf_size", [1, 2, 4, 8])
@pytest.mark.parametrize("axes", ["longest", "all"])
def test_invariants_random_boxes(leaf_size, axes, gen):
    lo = torch.rand(3000, 3, generator=gen) * 10
    hi = lo + torch.rand(3000, 3, generator=gen) * 0.5
    bvh = build_bvh(lo, hi, leaf_size=leaf_size, axes=axes)
    _check_invariants(bvh, lo, hi, leaf_size)
    assert bvh.depth < 40


def test_identical_centroids_split_by_position():
    lo = torch.zeros(50, 3)
    hi = torch.ones(50, 3)
    bvh = build_bvh(lo, hi, leaf_size=4)
    _check_invariants(bvh, lo, hi, 4)


def test_empty_and_single():
    bvh = build_bvh(torch.zeros(0, 3), torch.zeros(0, 3))
    assert bvh.num_nodes == 1 and int(bvh.count[0]) == 0
    bvh = build_bvh(torch.zeros(1, 3), torch.ones(1, 3))
    assert bvh.num_nodes == 1 and int(bvh.count[0]) == 1


def test_sah_beats_random_order(gen):
    # The SAH tree of clustered boxes costs far less than a tree over 1 bin (no useful split).
    lo = torch.cat([torch.rand(500, 3, generator=gen), torch.rand(500, 3, generator=gen) + 10])
    hi = lo + 0.01
    good = build_bvh(lo, hi, bins=16).sah_cost()
    coarse = build_bvh(lo, hi, bins=2).sah_cost()
    assert good < coarse


def test_bad_options():
    lo = torch.zeros(4, 3)
    with pytest.raises(ValueError, match="leaf_size"):
        build_bvh(lo, lo, leaf_size=0)
    with pytest.raises(ValueError, match="bins"):
        build_bvh(lo, lo, bins=1)
    with pytest.raises(ValueError, match="axes"):
        build_bvh(lo, lo, axes="x")
    with pytest.raises(ValueError, match=r"\(P,3\)"):
        build_bvh(torch.zeros(4, 2), torch.zeros(4, 2))
