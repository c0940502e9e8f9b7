"""The light BVH build: binned SAOH splits, level by level with tensor ops.

:func:`build_fields` (behind :meth:`~torchrt.lights.light_bvh.tree.LightBVH.build`) clusters
the lights into a binary tree with the surface area orientation heuristic (SAOH) of Conty
Estevez and Kulla: the cost of a cluster is ``phi * M_A * M_Omega`` (power times a box-area
measure times the measure of the directions its cone can emit into), weighted by pbrt-v4's
``Kr`` aspect term, evaluated at 12 bucket boundaries along each axis. The build runs level by
level: every open node of a level is binned, costed and partitioned at once with tensor ops
(the segmented pieces of :mod:`torchrt.geometry.segments`, shared with the geometry BVH), and
the Python loop is over levels.

References:
    A. Conty Estevez, C. Kulla, "Importance Sampling of Many Lights with Adaptive Tree
    Splitting", Proc. ACM Comput. Graph. Interact. Tech. 1(2) (HPG 2018): the SAOH.
    pbrt-v4, ``BVHLightSampler::EvaluateCost`` and ``buildBVH`` (``src/pbrt/lightsamplers.h/.cpp``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import torch

from torchrt.geometry.segments import allocate_children, gather_level, level_bins, partition_slots, segment_reduce
from torchrt.lights.light_bvh.bounds import LightBounds, _cone_union, _group_cones, _normalize_or
from torchrt.lights.light_bvh.importance import _R, F64, _node_table, _saoh_cost

__all__ = ["DEFAULT_BUCKETS", "DEFAULT_DISTANCE_CLAMP", "DEFAULT_MAX_DEPTH", "build_fields"]

#: pbrt-v4's bucket count for the SAOH.
DEFAULT_BUCKETS = 12
#: The tree is kept at most this deep (median splits take over where the SAOH would exceed it).
DEFAULT_MAX_DEPTH = 64
#: Importance distances are clamped below by this fraction of a node's bounding radius; chosen with
#: ``benchmarks/bench_light_bvh.py`` (1.0, the whole half-diagonal, gave 5-8x higher variance).
DEFAULT_DISTANCE_CLAMP = 0.3


class _Lights(NamedTuple):
    """The bounded lights with positive power, as float64 arrays indexed by their rank in ``ids``."""

    ids: torch.Tensor  # (Kt,) int64 index of each among all lights
    lo: torch.Tensor  # (Kt,3) box minima
    hi: torch.Tensor  # (Kt,3) box maxima
    axis: torch.Tensor  # (Kt,3) unit emission axes
    theta_o: torch.Tensor  # (Kt,) normal-cone half-angles
    cos_e: torch.Tensor  # (Kt,) cosines of the emission spreads
    theta_e: torch.Tensor  # (Kt,) emission spreads
    power: torch.Tensor  # (Kt,) powers
    two_sided: torch.Tensor  # (Kt,) 1.0 for two-sided emitters
    centroid: torch.Tensor  # (Kt,3) box centres


@dataclass
class _Nodes:
    """Per-node arrays of a tree under construction, allocated for ``2 Kt - 1`` nodes."""

    lo: torch.Tensor
    hi: torch.Tensor
    axis: torch.Tensor
    theta: torch.Tensor
    cos_e: torch.Tensor
    power: torch.Tensor
    power2: torch.Tensor
    two: torch.Tensor
    child: torch.Tensor
    parent: torch.Tensor
    light: torch.Tensor
    start: torch.Tensor
    count: torch.Tensor

    @staticmethod
    def allocate(m: int, device: torch.device) -> _Nodes:
        """Zeros, with -1 for the child, parent and light of every node."""
        box = torch.zeros(m, 3, dtype=F64, device=device)
        scalar = torch.zeros(m, dtype=F64, device=device)
        none = torch.full((m,), -1, dtype=torch.int64, device=device)
        index = torch.zeros(m, dtype=torch.int64, device=device)
        return _Nodes(box, box.clone(), box.clone(), scalar, scalar.clone(), scalar.clone(), scalar.clone(),
                      scalar.clone(), none, none.clone(), none.clone(), index, index.clone())  # fmt: skip


def build_fields(
    bounds: LightBounds,
    buckets: int = DEFAULT_BUCKETS,
    max_depth: int = DEFAULT_MAX_DEPTH,
    distance_clamp: float = DEFAULT_DISTANCE_CLAMP,
) -> dict[str, Any]:
    """The flattened light BVH over ``bounds`` (Conty Estevez and Kulla 2018; binned SAOH, level by level).

    Args:
        bounds: the lights' bounds.
        buckets: SAOH buckets per axis.
        max_depth: deepest tree allowed.
        distance_clamp: fraction of a node's bounding radius below which importance distances are clamped.

    Returns:
        The fields of :class:`~torchrt.lights.light_bvh.tree.LightBVH`, by name (the options are
        described and validated as for :meth:`~torchrt.lights.light_bvh.tree.LightBVH.build`).

    Raises:
        ValueError: bad options, or non-finite bounds or powers, or negative powers.
    """
    if not 2 <= buckets <= 64:
        raise ValueError(f"buckets must be in 2..64, got {buckets}")
    if not 8 <= max_depth <= 64:
        raise ValueError(f"max_depth must be in 8..64, got {max_depth}")
    if not 0 <= distance_clamp <= 1:
        raise ValueError(f"distance_clamp must be in [0, 1], got {distance_clamp}")
    power_all = bounds.power.detach().to(F64)
    if not bool(torch.isfinite(power_all).all()) or bool((power_all < 0).any()):
        raise ValueError("LightBounds.power must be finite and >= 0")
    infinite_ids = (bounds.infinite & (power_all > 0)).nonzero().flatten()
    finite_ids = (~bounds.infinite & (power_all > 0)).nonzero().flatten()
    k_f = int(finite_ids.numel())
    if k_f > 2 ** (max_depth - 1):
        raise ValueError(f"max_depth {max_depth} is too small for {k_f} lights")
    lights = _bounded_lights(bounds, finite_ids, power_all)
    nodes = _Nodes.allocate(max(2 * k_f - 1, 0), bounds.power.device)
    order, level_offsets = _build_levels(lights, nodes, buckets, max_depth)
    return _flatten(lights, nodes, order, level_offsets, infinite_ids, bounds.count, distance_clamp)


def _bounded_lights(bounds: LightBounds, ids: torch.Tensor, power_all: torch.Tensor) -> _Lights:
    """The float64 arrays of the lights ``ids`` (bounded, positive power)."""
    lo = bounds.lo.detach()[ids].to(F64)
    hi = bounds.hi.detach()[ids].to(F64)
    if not bool(torch.isfinite(lo).all() & torch.isfinite(hi).all()):
        raise ValueError("LightBounds.lo/hi must be finite for bounded lights")
    z = torch.tensor([0.0, 0.0, 1.0], dtype=F64, device=bounds.power.device)
    w = _normalize_or(bounds.axis.detach()[ids].to(F64), z.expand(ids.numel(), 3))
    theta_o = torch.acos(bounds.cos_theta_o.detach()[ids].to(F64).clamp(-1, 1))
    cos_e = bounds.cos_theta_e.detach()[ids].to(F64).clamp(-1, 1)
    theta_e = torch.acos(cos_e)
    pw = power_all[ids]
    two = bounds.two_sided[ids].to(F64)
    return _Lights(ids, lo, hi, w, theta_o, cos_e, theta_e, pw, two, 0.5 * (lo + hi))


def _renumber(keep: torch.Tensor, n: int) -> torch.Tensor:
    """(n,) int64 rank of every index among the sorted indices ``keep``, -1 for the others."""
    remap = torch.full((n,), -1, dtype=torch.int64, device=keep.device)
    remap[keep] = torch.arange(keep.numel(), device=keep.device)
    return remap


def _build_levels(lights: _Lights, nodes: _Nodes, buckets: int, max_depth: int) -> tuple[torch.Tensor, list[int]]:
    """Fill ``nodes`` level by level from the root; returns the leaf order of the lights and the level offsets."""
    dev = lights.power.device
    k_f = int(lights.ids.numel())
    order = torch.arange(k_f, dtype=torch.int64, device=dev)
    level_offsets = [0]
    starts = torch.zeros(1 if k_f else 0, dtype=torch.int64, device=dev)
    counts = torch.full_like(starts, k_f)
    ids = torch.zeros_like(starts)
    next_id = 1 if k_f else 0
    level = 0
    while starts.numel() > 0:
        k = starts.numel()
        offsets, seg, local, pid = gather_level(order, starts, counts)
        nlo, nhi = _store_level(lights, nodes, ids, seg, offsets, pid)
        nodes.start[ids], nodes.count[ids] = starts, counts
        leaf = counts == 1
        nodes.light[ids[leaf]] = pid[offsets[leaf]]
        cand = (~leaf).nonzero().flatten()
        kc = int(cand.numel())
        if kc == 0:
            break
        # The nodes to split and their lights (segments stay contiguous and in order).
        remap = _renumber(cand, k)
        members = ~leaf[seg]
        segc, pidc, localc = remap[seg[members]], pid[members], local[members]
        counts_c, starts_c, ids_c = counts[cand], starts[cand], ids[cand]
        offsets_c = torch.cumsum(counts_c, 0) - counts_c
        room = max_depth - 2 - level
        go_right = _choose_sides(lights, segc, pidc, localc, counts_c, offsets_c, nhi[cand] - nlo[cand], buckets, room)
        # Partition each node's slots in place: left lights first.
        new_pos, n_left = partition_slots(~go_right, go_right, segc, offsets_c, starts_c)
        order[new_pos] = pidc
        # Children in adjacent pairs; the next level is one contiguous block.
        first, starts, counts, ids = allocate_children(next_id, starts_c, counts_c, n_left)
        nodes.child[ids_c] = first
        nodes.parent[first], nodes.parent[first + 1] = ids_c, ids_c
        next_id += 2 * kc
        level_offsets.append(int(first[0]))
        level += 1
    level_offsets.append(next_id)
    return order, level_offsets


def _store_level(
    lights: _Lights, nodes: _Nodes, ids: torch.Tensor, seg: torch.Tensor, offsets: torch.Tensor, pid: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Write the bounds, cones and powers of a level's nodes ``ids`` from their lights; returns their boxes."""
    k = ids.numel()
    dev = ids.device
    nlo = segment_reduce(lights.lo[pid], seg, k, "amin", math.inf)
    nhi = segment_reduce(lights.hi[pid], seg, k, "amax", -math.inf)
    w = lights.axis[pid]
    _, nax, nth = _group_cones(seg, k, w, lights.theta_o[pid], w[offsets])
    nodes.lo[ids], nodes.hi[ids], nodes.axis[ids], nodes.theta[ids] = nlo, nhi, nax, nth
    nodes.cos_e[ids] = segment_reduce(lights.cos_e[pid], seg, k, "amin", 1.0)
    nodes.two[ids] = segment_reduce(lights.two_sided[pid], seg, k, "amax", 0.0)
    pw = lights.power[pid]
    nodes.power[ids] = torch.zeros(k, dtype=F64, device=dev).index_add_(0, seg, pw)
    nodes.power2[ids] = torch.zeros(k, dtype=F64, device=dev).index_add_(0, seg, pw**2)
    return nlo, nhi


def _choose_sides(
    lights: _Lights,
    segc: torch.Tensor,
    pidc: torch.Tensor,
    localc: torch.Tensor,
    counts_c: torch.Tensor,
    offsets_c: torch.Tensor,
    node_ext: torch.Tensor,
    buckets: int,
    room: int,
) -> torch.Tensor:
    """(T,) bool, every light of the nodes being split goes to the right child.

    The SAOH's cheapest bucket boundary where there is one; halves by position where the
    centroids all coincide; a median split along the longest centroid axis where a child would
    not fit in the ``room`` levels left below it.
    """
    kc = counts_c.numel()
    cc = lights.centroid[pidc]
    clo = segment_reduce(cc, segc, kc, "amin", math.inf)
    cext = segment_reduce(cc, segc, kc, "amax", -math.inf) - clo
    best_cost, best_bin, member_bin = _saoh_splits(lights, segc, pidc, cc, clo, cext, node_ext, counts_c, buckets)
    can = torch.isfinite(best_cost)
    go_right = torch.where(can[segc], member_bin > best_bin[segc], localc >= (counts_c // 2)[segc])
    # Keep the tree within max_depth: a child must fit in the levels left below it.
    if room < 62:
        n_right = torch.zeros(kc, dtype=torch.int64, device=segc.device).index_add_(0, segc, go_right.long())
        force = torch.maximum(n_right, counts_c - n_right) > 2**room
        if bool(force.any()):
            axis_f = cext.argmax(1)
            coord = cc.gather(1, axis_f[segc][:, None]).squeeze(1)
            perm = torch.argsort(coord, stable=True)
            perm = perm[torch.argsort(segc[perm], stable=True)]
            rank = torch.empty_like(perm)
            rank[perm] = torch.arange(perm.numel(), device=segc.device) - offsets_c[segc[perm]]
            go_right = torch.where(force[segc], rank >= (counts_c // 2)[segc], go_right)
    return go_right


def _saoh_splits(
    lights: _Lights,
    segc: torch.Tensor,
    pidc: torch.Tensor,
    cc: torch.Tensor,
    clo: torch.Tensor,
    cext: torch.Tensor,
    node_ext: torch.Tensor,
    counts_c: torch.Tensor,
    buckets: int,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The cheapest SAOH split of every node of three or more lights (two lights: one per child).

    Returns:
        ``(cost (kc,), bucket (kc,), light_bucket (T,))``: the cost (inf where no boundary
        splits the node), the last bucket of the left side, and every light's bucket along the
        chosen axis.
    """
    kc = counts_c.numel()
    dev = segc.device
    best_cost = torch.full((kc,), math.inf, dtype=F64, device=dev)
    best_bin = torch.zeros(kc, dtype=torch.int64, device=dev)
    member_bin = torch.zeros_like(segc)
    big = (counts_c > 2).nonzero().flatten()
    if big.numel() == 0:
        return best_cost, best_bin, member_bin
    kb = int(big.numel())
    remap_b = _renumber(big, kc)
    in_big = (counts_c > 2)[segc]
    segb = remap_b[segc[in_big]]
    bins = level_bins(buckets, segb.numel(), kb)
    cost, bins_b = _split_costs(bins, segb, kb, pidc[in_big], cc[in_big], clo[big], cext[big], node_ext[big], lights)
    cmin, best = cost.min(1)
    best_dim = best // (bins - 1)
    best_cost[big], best_bin[big] = cmin, best % (bins - 1)
    member_bin[in_big] = bins_b.gather(1, best_dim[segb][:, None]).squeeze(1)
    return best_cost, best_bin, member_bin


def _split_costs(
    bins: int,
    segc: torch.Tensor,
    kc: int,
    pidc: torch.Tensor,
    cc: torch.Tensor,
    clo: torch.Tensor,
    cext: torch.Tensor,
    next_: torch.Tensor,
    lights: _Lights,
) -> tuple[torch.Tensor, torch.Tensor]:
    """SAOH cost of splitting each of ``kc`` nodes after each of ``bins - 1`` buckets along each axis.

    The three axes are batched: bucket rows ``dim * kc + node``. The cones of the bucket
    prefixes and suffixes are grown one bucket at a time with :func:`_cone_union`.

    Returns:
        ``(cost (kc, 3 (bins-1)), bucket (T,3))``: costs by axis then boundary, inf where a
        side is empty or the centroids do not spread along the axis; every light's bucket.
    """
    dev = cc.device
    t = segc.numel()
    tiny = torch.finfo(F64).tiny
    scale = torch.where(cext > 0, bins / cext.clamp(min=tiny), torch.zeros_like(cext))  # (kc,3)
    b = ((cc - clo[segc]) * scale[segc]).long().clamp_(0, bins - 1)  # (T,3)
    key = ((torch.arange(3, device=dev)[None, :] * kc + segc[:, None]) * bins + b).reshape(-1)
    rows, nb = 3 * kc, 3 * kc * bins

    def rep(x: torch.Tensor) -> torch.Tensor:
        return x[:, None].expand(t, 3, *x.shape[1:]).reshape(3 * t, *x.shape[1:])

    plo, phi = rep(lights.lo[pidc]), rep(lights.hi[pidc])
    pax, pth = rep(lights.axis[pidc]), rep(lights.theta_o[pidc])
    bcnt = torch.bincount(key, minlength=nb).view(rows, bins)
    blo = segment_reduce(plo, key, nb, "amin", math.inf).view(rows, bins, 3)
    bhi = segment_reduce(phi, key, nb, "amax", -math.inf).view(rows, bins, 3)
    bpow = torch.zeros(nb, dtype=F64, device=dev).index_add_(0, key, rep(lights.power[pidc])).view(rows, bins)
    bthe = segment_reduce(rep(lights.theta_e[pidc]), key, nb, "amax", 0.0).view(rows, bins)
    last = torch.full((nb,), -1, dtype=torch.int64, device=dev)
    last.scatter_reduce_(0, key, torch.arange(key.numel(), device=dev), "amax", include_self=True)
    _, bax, bth = _group_cones(key, nb, pax, pth, pax[last.clamp(min=0)])
    bax = bax.view(rows, bins, 3)
    bth = torch.where(bcnt > 0, bth.view(rows, bins), -math.inf)

    def side(flip: bool) -> tuple[torch.Tensor, torch.Tensor]:
        def f(x: torch.Tensor) -> torch.Tensor:
            return x.flip(1) if flip else x

        fax, fth = f(bax), f(bth)
        run_w, run_th = fax[:, 0], fth[:, 0]
        cones = [run_th]
        for i in range(1, bins):
            run_w, run_th = _cone_union(run_w, run_th, fax[:, i], fth[:, i])
            cones.append(run_th)
        sth = torch.stack(cones, 1)
        cnt = torch.cumsum(f(bcnt), 1)
        slo, shi = torch.cummin(f(blo), 1).values, torch.cummax(f(bhi), 1).values
        spow, sthe = torch.cumsum(f(bpow), 1), torch.cummax(f(bthe), 1).values
        return f(cnt), f(_saoh_cost(spow, slo, shi, sth, sthe))

    cnt_l, cost_l = side(False)
    cnt_r, cost_r = side(True)
    kr = (next_.amax(1, keepdim=True) / next_.clamp(min=tiny)).T.reshape(rows)
    cost = kr[:, None] * (cost_l[:, :-1] + cost_r[:, 1:])
    spread = (cext > 0).T.reshape(rows)
    ok = (cnt_l[:, :-1] > 0) & (cnt_r[:, 1:] > 0) & spread[:, None] & torch.isfinite(cost)
    cost = torch.where(ok, cost, torch.full_like(cost, math.inf))
    return cost.view(3, kc, bins - 1).permute(1, 0, 2).reshape(kc, 3 * (bins - 1)), b


def _flatten(
    lights: _Lights,
    nodes: _Nodes,
    order: torch.Tensor,
    level_offsets: list[int],
    infinite_ids: torch.Tensor,
    num_total: int,
    distance_clamp: float,
) -> dict[str, Any]:
    """The node feature table and the other fields of the tree, cut to its ``level_offsets[-1]`` nodes."""
    m = level_offsets[-1]
    dev = order.device
    finite_ids = lights.ids
    k_f = int(finite_ids.numel())
    node_lo, node_hi = nodes.lo[:m], nodes.hi[:m]
    feat = _node_table(node_lo, node_hi, nodes.axis[:m], nodes.theta[:m], nodes.cos_e[:m], nodes.power[:m],
                       nodes.two[:m], distance_clamp)  # fmt: skip
    cnt = nodes.count[:m].to(F64).clamp(min=1)
    mean = nodes.power[:m] / cnt
    var = (nodes.power2[:m] / cnt - mean**2).clamp(min=0)
    light = nodes.light[:m]
    is_leaf = light >= 0
    light = torch.where(is_leaf, finite_ids[light.clamp(min=0)] if k_f else light, -1)
    leaf_of_light = torch.full((num_total,), -1, dtype=torch.int64, device=dev)
    leaf_nodes = is_leaf.nonzero().flatten()
    leaf_of_light[light[leaf_nodes]] = leaf_nodes
    radius0 = float(feat[0, _R]) if m else 0.0
    scale = 2 * radius0 if radius0 > torch.finfo(F64).tiny else 1.0
    return {
        "feat": feat, "lo": node_lo, "hi": node_hi, "child": nodes.child[:m], "parent": nodes.parent[:m],
        "light": light, "start": nodes.start[:m], "count": nodes.count[:m], "power_mean": mean, "power_var": var,
        "order": finite_ids[order], "leaf_of_light": leaf_of_light, "infinite_lights": infinite_ids,
        "num_lights": num_total, "level_offsets": tuple(level_offsets), "scale": scale,
        "power_scale": float(lights.power.mean()) if k_f else 1.0,
    }  # fmt: skip
