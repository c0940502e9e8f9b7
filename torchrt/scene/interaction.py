"""The geometry at ray hits: positions, geometric and shading normals, shape ids."""

from __future__ import annotations

import math

import torch

from torchrt.geometry.records import Hits
from torchrt.scene.records import ScenePrimitives, SurfaceInteraction

__all__ = ["surface_interaction"]


def _polar(xy: torch.Tensor) -> torch.Tensor:
    """Mitsuba 3's disk uv ``(r, phi / 2 pi)`` of (N,2) local xy, ``phi`` in ``[0, 2 pi)`` from +x."""
    v = torch.atan2(xy[:, 1], xy[:, 0]) / (2 * math.pi)
    return torch.stack([xy.norm(dim=1), torch.where(v < 0, v + 1, v)], 1)


def surface_interaction(
    prims: ScenePrimitives, origins: torch.Tensor, directions: torch.Tensor, hits: Hits, with_uv: bool = False
) -> SurfaceInteraction:
    """Positions, normals and shape ids at ``hits`` of the rays ``(origins, directions)``.

    Triangles: the barycentric point, the winding normal ``(v1 - v0) x (v2 - v0)`` and the
    interpolated vertex normal (the geometric one where the mesh has none). Spheres: the ray's
    point projected onto the sphere and the outward normal. Lanes that missed hold zeros.
    """
    valid = hits.prim_id >= 0
    num_tri = prims.num_triangles
    prim = hits.prim_id.clamp(min=0)
    is_tri = valid & (prim < num_tri)
    tid = prim.clamp(max=max(num_tri - 1, 0))
    zeros = torch.zeros_like(origins)
    if num_tri:
        tri = prims.triangles.index_select(0, tid)
        b1, b2 = hits.uv[:, 0:1], hits.uv[:, 1:2]
        p_tri = (1 - b1 - b2) * tri[:, 0] + b1 * tri[:, 1] + b2 * tri[:, 2]
        n_tri = torch.nn.functional.normalize(torch.linalg.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), dim=1)
        nv = prims.triangle_normals.index_select(0, tid)
        ns_tri = torch.nn.functional.normalize((1 - b1 - b2) * nv[:, 0] + b1 * nv[:, 1] + b2 * nv[:, 2], dim=1)
        ns_tri = torch.where(prims.triangle_has_normals.index_select(0, tid)[:, None], ns_tri, n_tri)
    else:
        p_tri = n_tri = ns_tri = zeros
    is_sph = valid & ~is_tri
    num_sph = prims.sphere_center.shape[0]
    if num_sph:
        sid = (prim - num_tri).clamp(0, num_sph - 1)
        c, r = prims.sphere_center.index_select(0, sid), prims.sphere_radius.index_select(0, sid)[:, None]
        p_ray = origins + hits.t.nan_to_num(posinf=0.0)[:, None] * directions
        n_sph = torch.nn.functional.normalize(p_ray - c, dim=1)
        p_sph = c + r * n_sph
    else:
        p_sph = n_sph = zeros
    uv = None
    if with_uv:
        uv = torch.zeros_like(origins[:, :2])
        if num_tri:
            bary = hits.uv.to(origins.dtype)
            if prims.triangle_uv is not None and prims.triangle_has_uv is not None:
                tuv = prims.triangle_uv.index_select(0, tid)
                inter = (1 - b1 - b2) * tuv[:, 0] + b1 * tuv[:, 1] + b2 * tuv[:, 2]
                if prims.triangle_polar_uv is not None and bool(prims.triangle_polar_uv.any()):
                    inter = torch.where(prims.triangle_polar_uv.index_select(0, tid)[:, None], _polar(inter), inter)
                bary = torch.where(prims.triangle_has_uv.index_select(0, tid)[:, None], inter, bary)
            uv = torch.where(is_tri[:, None], bary, uv)
        if num_sph:
            # Mitsuba's sphere: phi from +x towards +y, theta from +z, about the centre, in its frame.
            local = n_sph
            if prims.sphere_to_local is not None:
                local = torch.einsum("nij,nj->ni", prims.sphere_to_local.index_select(0, sid), n_sph)
            phi = torch.atan2(local[:, 1], local[:, 0])
            phi = torch.where(phi < 0, phi + 2 * math.pi, phi)
            theta = torch.acos(local[:, 2].clamp(-1.0, 1.0))
            uv = torch.where(is_sph[:, None], torch.stack([phi / (2 * math.pi), theta / math.pi], 1), uv)
    p = torch.where(is_tri[:, None], p_tri, torch.where(is_sph[:, None], p_sph, zeros))
    n = torch.where(is_tri[:, None], n_tri, torch.where(is_sph[:, None], n_sph, zeros))
    ns = torch.where(is_tri[:, None], ns_tri, torch.where(is_sph[:, None], n_sph, zeros))
    shape = torch.where(valid, prims.prim_shape.index_select(0, prim) if prims.prim_shape.numel() else prim, -1)
    return SurfaceInteraction(p, n, ns, shape, valid, uv)
