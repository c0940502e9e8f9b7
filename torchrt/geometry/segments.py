"""Segmented tensor operations for building binary trees level by level.

A tree under construction keeps a permutation ``order`` of its primitives; every open node of
the current level owns the contiguous run of slots ``order[start : start + count]``. A level is
processed at once: :func:`gather_level` lists the members of all its nodes node after node,
each tagged with its node (its segment); :func:`segment_reduce` reduces member rows per node;
:func:`partition_slots` reorders each node's run in place, left members first, with prefix sums;
:func:`allocate_children` numbers the children in adjacent pairs and lists the next level.
Everything is integer work or an exact ``amin``/``amax``, so the results do not depend on the
order in which the device processes the members.
"""

from __future__ import annotations

import math

import torch

__all__ = ["allocate_children", "gather_level", "level_bins", "partition_slots", "segment_reduce"]


def segment_reduce(
    values: torch.Tensor, seg: torch.Tensor, n: int, reduce: str, fill: float | None = None
) -> torch.Tensor:
    """Per-segment ``amin`` or ``amax`` of the rows of ``values``.

    Args:
        values: (T, ...) rows.
        seg: (T,) int64 segment of every row, in ``[0, n)``.
        n: number of segments.
        reduce: ``"amin"`` or ``"amax"``.
        fill: the value of empty segments; ``+inf`` for ``"amin"`` and ``-inf`` for ``"amax"`` by default.

    Returns:
        (n, ...) the reduction of every segment's rows.

    Raises:
        ValueError: an unknown ``reduce``.
    """
    if reduce not in ("amin", "amax"):
        raise ValueError(f"reduce must be 'amin' or 'amax', got {reduce!r}")
    if fill is None:
        fill = math.inf if reduce == "amin" else -math.inf
    out = torch.full((n, *values.shape[1:]), fill, dtype=values.dtype, device=values.device)
    index = seg.view(-1, *([1] * (values.ndim - 1))).expand_as(values)
    return out.scatter_reduce_(0, index, values, reduce=reduce, include_self=True)


def gather_level(
    order: torch.Tensor, starts: torch.Tensor, counts: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The members of a level's nodes, node after node.

    Args:
        order: (P,) int64 primitive in every slot.
        starts: (k,) int64 first slot of every node.
        counts: (k,) int64 number of slots of every node.

    Returns:
        ``(offsets (k,), seg (T,), local (T,), members (T,))`` with ``T = counts.sum()``: the
        position of every node's first member in the flat list, every member's node, its rank
        within its node, and the primitive it is.
    """
    offsets = torch.cumsum(counts, 0) - counts
    seg = torch.repeat_interleave(torch.arange(counts.numel(), device=counts.device), counts)
    local = torch.arange(seg.numel(), device=counts.device) - offsets[seg]
    return offsets, seg, local, order[starts[seg] + local]


def level_bins(bins: int, members: int, nodes: int) -> int:
    """Bins per axis for one level: ``bins``, or twice the mean members per node (at least 4) where that is fewer.

    Deep levels hold few primitives per node; binning them finely costs work and finds nothing
    better.
    """
    return int(min(bins, max(4, 2 * -(-members // nodes))))


def partition_slots(
    go_left: torch.Tensor, go_right: torch.Tensor, seg: torch.Tensor, offsets: torch.Tensor, starts: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """A stable partition of every node's slots: its left members first, then its right ones, each in their order.

    Args:
        go_left: (T,) bool, the member goes to the left child.
        go_right: (T,) bool, the member goes to the right child (a member in neither is not placed).
        seg: (T,) int64 node of every member, as from :func:`gather_level`.
        offsets: (k,) int64 flat position of every node's first member.
        starts: (k,) int64 first slot of every node.

    Returns:
        ``(new_slot (T,), n_left (k,))``: the slot of every placed member (write
        ``order[new_slot] = members`` for the placed ones) and the size of every left child.
    """
    gl, gr = go_left.long(), go_right.long()
    left_rank = torch.cumsum(gl, 0) - gl
    left_rank = left_rank - left_rank[offsets][seg]
    right_rank = torch.cumsum(gr, 0) - gr
    right_rank = right_rank - right_rank[offsets][seg]
    n_left = torch.zeros(offsets.numel(), dtype=torch.int64, device=seg.device).index_add_(0, seg, gl)
    new_slot = starts[seg] + torch.where(go_right, n_left[seg] + right_rank, left_rank)
    return new_slot, n_left


def allocate_children(
    next_id: int, starts: torch.Tensor, counts: torch.Tensor, n_left: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Children of the ``s`` nodes being split, in adjacent pairs numbered from ``next_id`` on.

    Args:
        next_id: the first free node index.
        starts: (s,) int64 first slot of every split node.
        counts: (s,) int64 its number of slots.
        n_left: (s,) int64 the size of its left child (its first ``n_left`` slots, after
            :func:`partition_slots`).

    Returns:
        ``(first (s,), child_starts (2s,), child_counts (2s,), child_ids (2s,))``: every split
        node's first child (the second is ``first + 1``), and the next level's nodes, the two
        children of every split node in turn.
    """
    first = next_id + 2 * torch.arange(starts.numel(), device=starts.device)
    child_starts = torch.stack([starts, starts + n_left], 1).reshape(-1)
    child_counts = torch.stack([n_left, counts - n_left], 1).reshape(-1)
    child_ids = torch.stack([first, first + 1], 1).reshape(-1)
    return first, child_starts, child_counts, child_ids
