"""Smooth vertex normals of a triangle mesh, as Mitsuba 3 makes them for a mesh file without any.

Each triangle adds its unit normal, weighted by the interior angle at the corner, to the normal of
each of its three corners' positions (G. Thuermer and C. A. Wuethrich, "Computing Vertex Normals
from Polygonal Facets", JGT 3(1), 1998; Mitsuba 3's ``Mesh::compute_normals``). Vertices at the
same position share one normal, so vertices split by a texture seam stay smooth across it.
"""

from __future__ import annotations

import torch

__all__ = ["angle_weighted_normals"]


def _unit(v: torch.Tensor) -> torch.Tensor:
    return torch.nn.functional.normalize(v, dim=-1)


def angle_weighted_normals(vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """(V,3) unit vertex normals of the mesh ``(vertices (V,3), faces (F,3))``.

    Degenerate triangles add nothing; a vertex that no triangle reaches gets ``(1, 0, 0)``, as in
    Mitsuba 3.

    Example:
        >>> v = torch.tensor([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
        >>> angle_weighted_normals(v, torch.tensor([[0, 1, 2]]))[0].tolist()
        [0.0, 0.0, 1.0]
    """
    positions, group = torch.unique(vertices, dim=0, return_inverse=True)
    p = vertices[faces]  # (F,3,3)
    cross = torch.linalg.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    length = cross.norm(dim=1, keepdim=True)
    n = torch.where(length > 0, cross / length.clamp(min=torch.finfo(p.dtype).tiny), torch.zeros_like(cross))
    acc = torch.zeros_like(positions)
    for k in range(3):
        a = _unit(p[:, (k + 1) % 3] - p[:, k])
        b = _unit(p[:, (k + 2) % 3] - p[:, k])
        # the angle between two unit vectors, accurately near 0 and pi (Mitsuba's unit_angle)
        dot = (a * b).sum(1)
        angle = torch.where(dot >= 0, 2 * torch.asin(0.5 * (a - b).norm(dim=1).clamp(max=2.0)),
                            torch.pi - 2 * torch.asin(0.5 * (a + b).norm(dim=1).clamp(max=2.0)))  # fmt: skip
        acc.index_add_(0, group[faces[:, k]], n * angle[:, None])
    length = acc.norm(dim=1, keepdim=True)
    fallback = torch.tensor([1.0, 0.0, 0.0], dtype=acc.dtype, device=acc.device).expand_as(acc)
    out = torch.where(length > 0, acc / length.clamp(min=torch.finfo(acc.dtype).tiny), fallback)
    return out[group]
