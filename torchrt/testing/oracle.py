"""Brute-force oracles: every ray against every primitive, the reference the BVH must equal."""

from __future__ import annotations

import torch

from torchrt.geometry.spheres import intersect_spheres
from torchrt.geometry.triangles import intersect_triangles, ray_shear

__all__ = ["brute_force_closest_hit"]


def brute_force_closest_hit(
    origin: torch.Tensor,
    direction: torch.Tensor,
    triangles: torch.Tensor,
    sphere_center: torch.Tensor | None = None,
    sphere_radius: torch.Tensor | None = None,
    t_max: torch.Tensor | None = None,
    chunk: int = 1 << 21,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Closest hit of each ray over all triangles, then all spheres (no acceleration structure).

    Primitive ids follow :class:`torchrt.Scene`: triangles ``0..T-1``, spheres ``T..``; ties keep
    the lowest id. Uses the same intersection kernels as the BVH, so the two must agree exactly.

    Args:
        origin: (N,3) ray origins.
        direction: (N,3) ray directions.
        triangles: (T,3,3) triangle vertices.
        sphere_center: (S,3) sphere centres, optional.
        sphere_radius: (S,) sphere radii, optional.
        t_max: (N,) upper bounds (default inf).
        chunk: ray-primitive pairs tested at once.

    Returns:
        ``(t, prim_id, uv)`` as in :meth:`torchrt.Scene.trace` (uv only for triangles).
    """
    n = origin.shape[0]
    best = torch.full((n,), float("inf"), dtype=origin.dtype) if t_max is None else t_max.clone()
    best_id = torch.full((n,), -1, dtype=torch.int64)
    best_uv = torch.zeros((n, 2), dtype=origin.dtype)
    shear = ray_shear(direction)
    zero = torch.zeros(1, dtype=origin.dtype)
    num_tri = triangles.shape[0]
    prims = [(i, "tri") for i in range(num_tri)]
    if sphere_center is not None and sphere_radius is not None:
        prims += [(num_tri + i, "sph") for i in range(sphere_center.shape[0])]
    per = max(1, chunk // max(n, 1))
    for start in range(0, num_tri, per):
        tri = triangles[start : start + per]
        m = tri.shape[0]
        o, s = origin.repeat_interleave(m, 0), shear.repeat_interleave(m, 0)
        v = tri.repeat(n, 1, 1)
        hit, t, b1, b2 = intersect_triangles(
            o, s, v[:, 0], v[:, 1], v[:, 2], zero.expand(n * m), best.repeat_interleave(m)
        )
        t = torch.where(hit, t, torch.full_like(t, float("inf"))).reshape(n, m)
        tm, am = t.min(1)
        upd = tm < best
        sel = torch.arange(n) * m + am
        best = torch.where(upd, tm, best)
        best_id = torch.where(upd, am + start, best_id)
        best_uv = torch.where(upd[:, None], torch.stack([b1[sel], b2[sel]], 1), best_uv)
    if sphere_center is not None and sphere_radius is not None:
        for i in range(sphere_center.shape[0]):
            c = sphere_center[i].expand(n, 3)
            r = sphere_radius[i].expand(n)
            hit, t = intersect_spheres(origin, direction, c, r, zero.expand(n), best)
            upd = hit & (t < best)
            best = torch.where(upd, t, best)
            best_id = torch.where(upd, num_tri + i, best_id)
            best_uv = torch.where(upd[:, None], torch.zeros_like(best_uv), best_uv)
    best = torch.where(best_id >= 0, best, torch.full_like(best, float("inf")))
    return best, best_id, best_uv
