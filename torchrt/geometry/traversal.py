"""Batched BVH traversal: closest hit and any hit, one node per ray per step.

Every ray keeps its own short stack (a per-ray stack beat a breadth-first frontier of
(ray, node) pairs by 1.2-2.7x in the prototype measured when the traversal was designed, and it needs
no sort).
One *step* advances every live ray by one node:

* at an internal node, both child boxes (stored next to each other) are slab-tested; the
  nearer child hit is entered next and the farther one pushed; with no child hit the ray pops;
* at a leaf, its primitives (at most ``leaf_size``, unrolled) are intersected and the ray pops.

The step is a pure function of tensors, so it runs eagerly or under ``torch.compile``
(inductor fuses its gathers and arithmetic into a few loops). Stack writes happen outside the
compiled function as one ``scatter_`` (writing a large tensor inside a compiled graph copies it).
The Python loop runs over steps only, and compacts the live rays every few steps.

Primitive data is stored in leaf order as (P,9) rows: a triangle's three vertices, or a
sphere's centre and radius (``kind`` 1).

The hit rule is free of visiting order. A candidate hit at ``t`` in a leaf whose box the ray
enters at ``near`` is ranked by the key ``max(t, near)``, and equal keys go to the lower primitive
id; the closest hit is the candidate with the smallest (key, id), and a box is skipped only when
its entry lies beyond the best key. The key differs from ``t`` only for a hit that rounding puts in
front of its own box (a hit on the box's face), and it is what makes the pruning safe: nothing in a
skipped box could have ranked first. So any traversal order and any node width return the same
hit, bit for bit: the native kernel (:mod:`torchrt.geometry.native`) visits 8-wide nodes nearest
first and agrees with this binary traversal exactly. Plain "first hit found with the smallest t"
would not: two hits within rounding of each other at a shared edge or vertex would then be
decided by which leaf came first.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import torch

from torchrt.geometry.bounds import safe_reciprocal, slab_test
from torchrt.geometry.bvh import BVH
from torchrt.geometry.spheres import intersect_spheres
from torchrt.geometry.triangles import intersect_triangles, ray_shear

__all__ = ["TraversalData", "compile_mode", "traverse"]

#: Steps between compactions of the live rays.
COMPACT_EVERY = 4
#: Rays traced together; bounds memory (about 400 bytes per ray with a 64-entry stack).
DEFAULT_BATCH = 1 << 18


class TraversalData:
    """BVH and primitive tensors in the layout the traversal step reads.

    Attributes:
        bounds: (M+1,6) node boxes.
        first: (M,) first child or first primitive slot.
        count: (M,) primitives in a leaf, 0 for internal nodes.
        prims: (P,9) primitive rows in leaf order.
        kind: (P,) int64, 0 triangle, 1 sphere, in leaf order.
        prim_id: (P,) int64 scene primitive id of each leaf slot.
        has_spheres: whether any slot is a sphere (otherwise sphere tests are skipped).
        leaf_size: the largest leaf.
        stack_size: stack entries per ray.
    """

    def __init__(self, bvh: BVH, prims: torch.Tensor, kind: torch.Tensor) -> None:
        self.bounds = bvh.bounds
        self.first = bvh.first
        self.count = bvh.count
        self.prims = prims[bvh.order].contiguous()
        self.kind = kind[bvh.order].contiguous()
        self.prim_id = bvh.order
        self.has_spheres = bool((kind == 1).any())
        self.leaf_size = max(bvh.leaf_size, 1)
        self.stack_size = bvh.depth + 1
        self.num_prims = int(prims.shape[0])


def _step(
    cur: torch.Tensor,
    sp: torch.Tensor,
    stack: torch.Tensor,
    best_t: torch.Tensor,
    best_k: torch.Tensor,
    best_id: torch.Tensor,
    best_slot: torch.Tensor,
    best_u: torch.Tensor,
    best_v: torch.Tensor,
    origin: torch.Tensor,
    direction: torch.Tensor,
    inv_dir: torch.Tensor,
    shear: torch.Tensor,
    t_min: torch.Tensor,
    t_max: torch.Tensor,
    bounds: torch.Tensor,
    first: torch.Tensor,
    count: torch.Tensor,
    prims: torch.Tensor,
    kind: torch.Tensor,
    prim_id: torch.Tensor,
    leaf_size: int,
    has_spheres: bool,
    any_hit: bool,
) -> tuple[torch.Tensor, ...]:
    """Advance every ray by one node; returns the new state and the stack push to apply."""
    alive = cur >= 0
    node = cur.clamp(min=0)
    cnt = count[node]
    fst = first[node]
    is_leaf = alive & (cnt > 0)
    is_inner = alive & (cnt == 0)
    # Internal nodes: test both children against the best key so far.
    left = torch.where(is_inner, fst, 0)
    box_l = bounds[left]
    box_r = bounds[left + 1]
    hit_l, near_l = slab_test(origin, inv_dir, box_l[:, :3], box_l[:, 3:], t_min, best_k)
    hit_r, near_r = slab_test(origin, inv_dir, box_r[:, :3], box_r[:, 3:], t_min, best_k)
    hit_l = hit_l & is_inner
    hit_r = hit_r & is_inner
    # Leaves: the entry distance of the leaf's own box ranks its hits (the order-free rule).
    box_s = bounds[node]
    _, near_s = slab_test(origin, inv_dir, box_s[:, :3], box_s[:, 3:], t_min, best_k)
    # Each primitive slot (masked lanes read slot 0, which stays in cache).
    found = torch.zeros_like(alive)
    for j in range(leaf_size):
        active = is_leaf & (cnt > j)
        slot = torch.where(active, fst + j, 0)
        row = prims[slot]
        hit, t, u, v = intersect_triangles(origin, shear, row[:, 0:3], row[:, 3:6], row[:, 6:9], t_min, t_max)
        if has_spheres:
            is_sphere = kind[slot] == 1
            hit_s, t_s = intersect_spheres(origin, direction, row[:, 0:3], row[:, 3], t_min, t_max)
            hit = torch.where(is_sphere, hit_s, hit)
            t = torch.where(is_sphere, t_s, t)
        hit = hit & active
        found = found | hit
        key = torch.maximum(t, near_s)
        pid = prim_id[slot]
        better = hit if any_hit else hit & ((key < best_k) | ((key == best_k) & (pid < best_id)))
        best_t = torch.where(better, t, best_t)
        best_k = torch.where(better, key, best_k)
        best_id = torch.where(better, pid, best_id)
        best_slot = torch.where(better, slot, best_slot)
        best_u = torch.where(better, u, best_u)
        best_v = torch.where(better, v, best_v)
    # Enter the nearer child, push the farther; otherwise pop.
    r_first = near_r < near_l
    both = hit_l & hit_r
    near = torch.where(r_first, left + 1, left)
    far = torch.where(r_first, left, left + 1)
    descend = hit_l | hit_r
    nxt = torch.where(both, near, torch.where(hit_l, left, left + 1))
    top = stack.gather(1, (sp - 1).clamp(min=0)[:, None]).squeeze(1)
    popped = torch.where(sp > 0, top, -1)
    pop = alive & ~descend
    new_cur = torch.where(descend, nxt, torch.where(pop, popped, -1))
    if any_hit:
        new_cur = torch.where(found, -1, new_cur)
    new_sp = sp + both.long() - (pop & (sp > 0)).long()
    return new_cur, new_sp, both, far, best_t, best_k, best_id, best_slot, best_u, best_v


_COMPILED: dict[str, Callable[..., tuple[torch.Tensor, ...]]] = {}


def compile_mode() -> str:
    """Traversal compilation switch from ``TORCHRT_COMPILE``: ``"auto"`` (default), ``"1"`` or ``"0"``.

    ``auto`` compiles the step for batches of at least 65,536 rays on a device where
    inductor works, and runs small batches (tests, probes) eagerly.
    """
    mode = os.environ.get("TORCHRT_COMPILE", "auto").lower()
    if mode not in ("auto", "0", "1"):
        raise ValueError(f"TORCHRT_COMPILE must be one of auto, 0, 1; got {mode!r}")
    return mode


def _step_fn(n: int, compile: bool | None) -> Callable[..., tuple[torch.Tensor, ...]]:
    if compile is None:
        mode = compile_mode()
        compile = mode == "1" or (mode == "auto" and n >= 65536)
    if not compile:
        return _step
    if "step" not in _COMPILED:
        # One graph per (leaf size, spheres, any-hit) variant: allow more than dynamo's default 8.
        import torch._dynamo.config as dynamo_config

        dynamo_config.recompile_limit = max(dynamo_config.recompile_limit, 64)
        _COMPILED["step"] = torch.compile(_step, dynamic=True, fullgraph=True)
    return _COMPILED["step"]


def traverse(
    data: TraversalData,
    origin: torch.Tensor,
    direction: torch.Tensor,
    t_min: torch.Tensor,
    t_max: torch.Tensor,
    any_hit: bool = False,
    compile: bool | None = None,
    batch_size: int = DEFAULT_BATCH,
    stats: dict[str, int] | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Trace rays through the BVH.

    Args:
        data: the scene's :class:`TraversalData`.
        origin: (N,3) ray origins.
        direction: (N,3) ray directions.
        t_min: (N,) open lower bounds.
        t_max: (N,) open upper bounds.
        any_hit: stop each ray at its first hit (occlusion) instead of finding the closest.
        compile: force (True) or forbid (False) the compiled step; None follows ``TORCHRT_COMPILE``.
        batch_size: rays traced together.
        stats: if given, receives ``steps`` (lane-steps executed) and ``iterations``.

    Returns:
        ``(t, prim_id, uv)``: (N,) hit distance (``inf`` on a miss), (N,) int64 scene primitive
        id (-1 on a miss), (N,2) barycentrics of triangle hits (0 for spheres and misses).
    """
    n = origin.shape[0]
    device, dtype = origin.device, origin.dtype
    out_t = torch.full((n,), float("inf"), dtype=dtype, device=device)
    out_id = torch.full((n,), -1, dtype=torch.int64, device=device)
    out_uv = torch.zeros((n, 2), dtype=dtype, device=device)
    if n == 0 or data.num_prims == 0:
        return out_t, out_id, out_uv
    for start in range(0, n, batch_size):
        sl = slice(start, min(start + batch_size, n))
        t, slot, uv = _traverse_batch(data, origin[sl], direction[sl], t_min[sl], t_max[sl], any_hit, compile, stats)
        hit = slot >= 0
        out_t[sl] = torch.where(hit, t, out_t[sl])
        out_id[sl] = torch.where(hit, data.prim_id[slot.clamp(min=0)], -1)
        out_uv[sl] = uv
    return out_t, out_id, out_uv


def _traverse_batch(
    data: TraversalData,
    origin: torch.Tensor,
    direction: torch.Tensor,
    t_min: torch.Tensor,
    t_max: torch.Tensor,
    any_hit: bool,
    compile: bool | None,
    stats: dict[str, int] | None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    n = origin.shape[0]
    device, dtype = origin.device, origin.dtype
    step = _step_fn(n, compile)
    # Per-ray constants.
    inv_dir = safe_reciprocal(direction)
    shear = ray_shear(direction)
    # Per-ray state; the stack has one spare column that absorbs the writes of rays not pushing.
    lanes = torch.arange(n, device=device)
    cur = torch.zeros(n, dtype=torch.int64, device=device)
    sp = torch.zeros(n, dtype=torch.int64, device=device)
    stack = torch.zeros((n, data.stack_size + 1), dtype=torch.int64, device=device)
    spare = data.stack_size
    best_t = torch.full((n,), float("inf"), dtype=dtype, device=device)
    best_k = t_max.clone()
    best_id = torch.full((n,), torch.iinfo(torch.int64).max, dtype=torch.int64, device=device)
    best_slot = torch.full((n,), -1, dtype=torch.int64, device=device)
    best_u = torch.zeros(n, dtype=dtype, device=device)
    best_v = torch.zeros(n, dtype=dtype, device=device)
    res_t, res_slot, res_u, res_v = best_t.clone(), best_slot.clone(), best_u.clone(), best_v.clone()
    o, d, tmin, tmax = origin, direction, t_min, t_max
    iterations = steps = 0
    while True:
        for _ in range(COMPACT_EVERY):
            cur, sp_new, push, far, best_t, best_k, best_id, best_slot, best_u, best_v = step(
                cur, sp, stack, best_t, best_k, best_id, best_slot, best_u, best_v, o, d, inv_dir, shear, tmin, tmax,
                data.bounds, data.first, data.count, data.prims, data.kind, data.prim_id,
                data.leaf_size, data.has_spheres, any_hit,
            )  # fmt: skip
            stack.scatter_(1, torch.where(push, sp, spare)[:, None], far[:, None])
            sp = sp_new
            iterations += 1
            steps += int(lanes.numel())
        alive = cur >= 0
        num_alive = int(alive.sum())
        if num_alive < lanes.numel():
            # Retire finished rays and compact the live ones.
            done = (~alive).nonzero().flatten()
            idx = lanes[done]
            res_t[idx], res_slot[idx], res_u[idx], res_v[idx] = (
                best_t[done],
                best_slot[done],
                best_u[done],
                best_v[done],
            )
            if num_alive == 0:
                break
            keep = alive.nonzero().flatten()
            lanes, cur, sp, stack = lanes[keep], cur[keep], sp[keep], stack[keep]
            best_t, best_k, best_id = best_t[keep], best_k[keep], best_id[keep]
            best_slot, best_u, best_v = best_slot[keep], best_u[keep], best_v[keep]
            o, d, tmin, tmax, inv_dir, shear = o[keep], d[keep], tmin[keep], tmax[keep], inv_dir[keep], shear[keep]
    if stats is not None:
        stats["steps"] = stats.get("steps", 0) + steps
        stats["iterations"] = stats.get("iterations", 0) + iterations
    sphere_slot = data.kind[res_slot.clamp(min=0)] == 1
    uv = torch.stack([res_u, res_v], 1)
    uv = torch.where((sphere_slot | (res_slot < 0))[:, None], torch.zeros_like(uv), uv)
    return res_t, res_slot, uv
