"""Binned SAH bounding volume hierarchy, built level by level with tensor ops.

The build never loops over primitives in Python: each iteration handles one whole level of
the tree. For every open node it bins the primitive centroids along all three axes, scans
the bins from both sides to get the surface area heuristic (SAH) cost of every split plane,
and partitions the node's primitives in place with a segmented prefix sum (the segmented
pieces, shared with the light BVH, are in :mod:`torchrt.geometry.segments`). The tree is
flattened in breadth-first order with the two children of a node stored next to each other,
so one gather fetches both child boxes during traversal.

References:
    I. Wald, "On fast Construction of SAH-based Bounding Volume Hierarchies", RT 2007 (binning).
    J. D. MacDonald, K. S. Booth, "Heuristics for ray tracing using space subdivision", 1990 (SAH).
    pbrt-v4, ``BVHAggregate::buildRecursive`` in ``src/pbrt/cpu/aggregates.cpp``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from torchrt.geometry.bounds import box_area
from torchrt.geometry.segments import allocate_children, gather_level, level_bins, partition_slots, segment_reduce

__all__ = ["BVH", "build_bvh"]

#: Defaults chosen by ``benchmarks/bench_rays.py --sweep`` (see benchmarks/RESULTS.md).
DEFAULT_LEAF_SIZE = 2
DEFAULT_BINS = 16
#: Cost of one node traversal step relative to one primitive test.
DEFAULT_TRAVERSAL_COST = 1.0


@dataclass(frozen=True)
class BVH:
    """A flattened binary BVH.

    Node ``i`` is internal when ``count[i] == 0``; its children are ``first[i]`` and
    ``first[i] + 1``. A leaf holds the primitives ``order[first[i] : first[i] + count[i]]``.

    Attributes:
        bounds: (M+1,6) node boxes ``lo | hi``; a trailing empty box pads the last child gather.
        first: (M,) int64 first child (internal) or first primitive slot (leaf).
        count: (M,) int64 primitive count, 0 for internal nodes.
        order: (P,) int64 original primitive index of each leaf slot.
        depth: number of levels (an upper bound on the traversal stack needed).
        leaf_size: the largest leaf.
    """

    bounds: torch.Tensor
    first: torch.Tensor
    count: torch.Tensor
    order: torch.Tensor
    depth: int
    leaf_size: int

    @property
    def num_nodes(self) -> int:
        """Number of nodes ``M``."""
        return int(self.first.shape[0])

    def to(self, device: torch.device | str) -> BVH:
        """Copy the tensors to ``device``."""
        return BVH(
            self.bounds.to(device),
            self.first.to(device),
            self.count.to(device),
            self.order.to(device),
            self.depth,
            self.leaf_size,
        )

    def sah_cost(self, traversal_cost: float = DEFAULT_TRAVERSAL_COST) -> float:
        """SAH cost of the tree relative to the root area: the expected work of a random ray."""
        lo, hi = self.bounds[:-1, :3].double(), self.bounds[:-1, 3:].double()
        area = box_area(lo, hi)
        root = float(area[0]) if float(area[0]) > 0 else 1.0
        inner = self.count == 0
        return float((area[inner].sum() * traversal_cost + (area * self.count.double())[~inner].sum()) / root)


def _sweep_areas(bin_lo: torch.Tensor, bin_hi: torch.Tensor, reverse: bool) -> torch.Tensor:
    """Areas of the union of bins ``0..i`` (``i..B-1`` when ``reverse``) for every ``i``: (K,B)."""
    num_bins = bin_lo.shape[1]
    steps = range(num_bins - 1, -1, -1) if reverse else range(num_bins)
    areas = [torch.empty(0)] * num_bins
    run_lo = run_hi = None
    for i in steps:
        run_lo = bin_lo[:, i] if run_lo is None else torch.minimum(run_lo, bin_lo[:, i])
        run_hi = bin_hi[:, i] if run_hi is None else torch.maximum(run_hi, bin_hi[:, i])
        areas[i] = box_area(run_lo, run_hi)
    return torch.stack(areas, dim=1)


def _best_split(
    pc: torch.Tensor,
    plo: torch.Tensor,
    phi: torch.Tensor,
    seg: torch.Tensor,
    axis: torch.Tensor,
    clo: torch.Tensor,
    extent: torch.Tensor,
    k: int,
    bins: int,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Best SAH split plane of each of ``k`` nodes along its own ``axis``.

    Returns:
        ``(cost, split_bin, prim_bin)``: (k,) unnormalised SAH cost ``nL AL + nR AR`` (inf when
        no plane separates the node's centroids), (k,) last bin of the left side, and (T,) the
        bin of each primitive.
    """
    c = pc.gather(1, axis[seg][:, None]).squeeze(1)
    c_lo = clo.gather(1, axis[:, None]).squeeze(1)
    ext = extent.gather(1, axis[:, None]).squeeze(1)
    scale = torch.where(ext > 0, bins / ext.clamp(min=torch.finfo(pc.dtype).tiny), torch.zeros_like(ext))
    b = ((c - c_lo[seg]) * scale[seg]).long().clamp_(0, bins - 1)
    key = seg * bins + b
    nb = k * bins
    bin_cnt = torch.bincount(key, minlength=nb).reshape(k, bins)
    bin_lo = segment_reduce(plo, key, nb, "amin").reshape(k, bins, 3)
    bin_hi = segment_reduce(phi, key, nb, "amax").reshape(k, bins, 3)
    cnt_l = torch.cumsum(bin_cnt, 1)
    cnt_r = bin_cnt.sum(1, keepdim=True) - cnt_l + bin_cnt
    area_l = _sweep_areas(bin_lo, bin_hi, reverse=False)
    area_r = _sweep_areas(bin_lo, bin_hi, reverse=True)
    # Split after bin i: left = bins 0..i, right = i+1..B-1.
    nl, nr = cnt_l[:, :-1], cnt_r[:, 1:]
    cost = nl * area_l[:, :-1] + nr * area_r[:, 1:]
    cost = torch.where((nl > 0) & (nr > 0), cost, torch.full_like(cost, float("inf")))
    best_cost, best_bin = cost.min(dim=1)
    return best_cost, best_bin, b


def build_bvh(
    lo: torch.Tensor,
    hi: torch.Tensor,
    leaf_size: int = DEFAULT_LEAF_SIZE,
    bins: int = DEFAULT_BINS,
    traversal_cost: float = DEFAULT_TRAVERSAL_COST,
    axes: str = "longest",
) -> BVH:
    """Build a binned-SAH BVH over primitive boxes.

    Args:
        lo: (P,3) primitive box minima (float32 or float64, finite).
        hi: (P,3) primitive box maxima.
        leaf_size: largest number of primitives in a leaf (1 to 16). A node at or below it
            becomes a leaf when the SAH says splitting does not pay.
        bins: SAH bins per axis (2 to 256); levels whose nodes hold few primitives use fewer.
        traversal_cost: cost of a traversal step relative to a primitive test.
        axes: ``"longest"`` bins only along the longest axis of each node's centroid bounds
            (pbrt-v4's choice); ``"all"`` tries all three axes (3x the binning work).

    Returns:
        The flattened :class:`BVH`, on the device of ``lo``.

    Raises:
        ValueError: on a bad option or shape, or non-finite boxes.

    Example:
        >>> lo = torch.rand(100, 3); bvh = build_bvh(lo, lo + 0.01)
        >>> int(bvh.count.sum())
        100
    """
    if not 1 <= leaf_size <= 16:
        raise ValueError(f"leaf_size must be in 1..16, got {leaf_size}")
    if not 2 <= bins <= 256:
        raise ValueError(f"bins must be in 2..256, got {bins}")
    if axes not in ("longest", "all"):
        raise ValueError(f"axes must be one of 'longest', 'all', got {axes!r}")
    if lo.ndim != 2 or lo.shape[1] != 3 or lo.shape != hi.shape:
        raise ValueError(f"lo and hi must both be (P,3), got {list(lo.shape)} and {list(hi.shape)}")
    if not (bool(torch.isfinite(lo).all()) and bool(torch.isfinite(hi).all())):
        # a NaN bound would make every node above it unreachable (the slab test fails on NaN)
        raise ValueError("lo and hi must be finite")
    device = lo.device
    num_prims = lo.shape[0]
    max_nodes = max(2 * num_prims - 1, 1)
    node_lo = torch.full((max_nodes, 3), float("inf"), dtype=lo.dtype, device=device)
    node_hi = torch.full((max_nodes, 3), float("-inf"), dtype=lo.dtype, device=device)
    first = torch.zeros(max_nodes, dtype=torch.int64, device=device)
    count = torch.zeros(max_nodes, dtype=torch.int64, device=device)
    order = torch.arange(num_prims, dtype=torch.int64, device=device)
    pad = torch.cat([node_lo[:1], node_hi[:1]], 1)
    if num_prims == 0:
        return BVH(torch.cat([pad, pad]), first[:1], count[:1], order, 1, leaf_size)

    centroid = 0.5 * (lo + hi)
    starts = torch.zeros(1, dtype=torch.int64, device=device)
    counts = torch.full((1,), num_prims, dtype=torch.int64, device=device)
    ids = torch.zeros(1, dtype=torch.int64, device=device)
    next_id = 1
    depth = 0
    tiny = torch.finfo(lo.dtype).tiny
    while starts.numel() > 0:
        depth += 1
        k = starts.numel()
        # Gather the primitives of this level, node after node.
        offsets, seg, local, pid = gather_level(order, starts, counts)
        plo, phi, pc = lo[pid], hi[pid], centroid[pid]
        nlo = segment_reduce(plo, seg, k, "amin")
        nhi = segment_reduce(phi, seg, k, "amax")
        node_lo[ids], node_hi[ids] = nlo, nhi
        clo = segment_reduce(pc, seg, k, "amin")
        extent = segment_reduce(pc, seg, k, "amax") - clo
        # Best SAH plane; few primitives per node on deep levels need fewer bins.
        num_bins = level_bins(bins, seg.numel(), k)
        candidates = [extent.argmax(dim=1)] if axes == "longest" else [torch.full_like(counts, a) for a in range(3)]
        best_cost = torch.full((k,), float("inf"), dtype=lo.dtype, device=device)
        best_bin = torch.zeros_like(counts)
        prim_bin = torch.zeros_like(seg)
        for axis in candidates:
            cost_a, bin_a, b_a = _best_split(pc, plo, phi, seg, axis, clo, extent, k, num_bins)
            better = cost_a < best_cost
            best_cost = torch.where(better, cost_a, best_cost)
            best_bin = torch.where(better, bin_a, best_bin)
            prim_bin = torch.where(better[seg], b_a, prim_bin)
        split_cost = traversal_cost + best_cost / box_area(nlo, nhi).clamp(min=tiny)
        can_split = torch.isfinite(best_cost)
        small = counts <= leaf_size
        make_leaf = (counts == 1) | (small & (~can_split | (counts.to(lo.dtype) <= split_cost)))
        # Leaves.
        first[ids[make_leaf]] = starts[make_leaf]
        count[ids[make_leaf]] = counts[make_leaf]
        split = ~make_leaf
        num_split = int(split.sum())
        if num_split == 0:
            break
        # Partition in place: the SAH side, or halves by position when all centroids coincide.
        go_right = torch.where(can_split[seg], prim_bin > best_bin[seg], local >= (counts[seg] // 2))
        in_split = split[seg]
        new_pos, n_left = partition_slots(in_split & ~go_right, in_split & go_right, seg, offsets, starts)
        order[new_pos[in_split]] = pid[in_split]
        # Children, allocated in adjacent pairs.
        parents = ids[split]
        child, starts, counts, ids = allocate_children(next_id, starts[split], counts[split], n_left[split])
        first[parents] = child
        next_id += 2 * num_split

    m = next_id
    bounds = torch.cat([node_lo[:m], node_hi[:m]], dim=1)
    return BVH(
        torch.cat([bounds, pad]).contiguous(),
        first[:m].contiguous(),
        count[:m].contiguous(),
        order,
        depth,
        int(count[:m].max()),
    )
