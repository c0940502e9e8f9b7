"""Records of a scene: its shapes as added, its flattened primitives, and the geometry at ray hits."""

from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = ["ScenePrimitives", "Shape", "SurfaceInteraction"]


@dataclass(frozen=True)
class SurfaceInteraction:
    """Geometry at the hit points of a ray batch (lanes that missed hold zeros).

    Attributes:
        p: (N,3) hit positions (barycentric interpolation for triangles, reprojected onto spheres).
        n: (N,3) unit geometric normals (triangle winding ``(v1 - v0) x (v2 - v0)``; outward for spheres).
        ns: (N,3) unit shading normals (interpolated vertex normals where the mesh has them, else ``n``).
        shape_id: (N,) int64 index of the shape hit, -1 on a miss.
        valid: (N,) bool, the ray hit something.
        uv: (N,2) surface coordinates, Mitsuba 3's: a mesh's interpolated vertex uv (its
            barycentrics where it has none), a disk's ``(r, phi / 2 pi)``, a sphere's
            ``(phi / 2 pi, theta / pi)`` in its own frame; None where the caller did not ask for them.
    """

    p: torch.Tensor
    n: torch.Tensor
    ns: torch.Tensor
    shape_id: torch.Tensor
    valid: torch.Tensor
    uv: torch.Tensor | None = None
    polar_uv: bool = False
    to_local: torch.Tensor | None = None


@dataclass(frozen=True)
class ScenePrimitives:
    """The flattened primitives of a built scene, in the unified numbering of primitive ids.

    Attributes:
        triangles: (T,3,3) vertices of triangles ``0..T-1`` (degenerate ones included).
        triangle_normals: (T,3,3) vertex normals (zeros where the mesh has none).
        triangle_has_normals: (T,) bool, the mesh has vertex normals.
        sphere_center: (S,3) centres of spheres ``T..T+S-1``.
        sphere_radius: (S,) their radii.
        prim_shape: (T+S,) int64 shape id of every primitive.
        triangle_uv: (T,3,2) vertex uv coordinates (zeros where the mesh has none), or None.
        triangle_has_uv: (T,) bool, the mesh has uv coordinates, or None.
        triangle_polar_uv: (T,) bool, the triangle's vertex uv are local xy to be turned into
            polar ``(r, phi / 2 pi)`` at the hit (Mitsuba's disk), or None.
        sphere_to_local: (S,3,3) rotation of world directions into each sphere's frame (the
            frame its uv is measured in), or None for the identity.
    """

    triangles: torch.Tensor
    triangle_normals: torch.Tensor
    triangle_has_normals: torch.Tensor
    sphere_center: torch.Tensor
    sphere_radius: torch.Tensor
    prim_shape: torch.Tensor
    triangle_uv: torch.Tensor | None = None
    triangle_has_uv: torch.Tensor | None = None
    triangle_polar_uv: torch.Tensor | None = None
    sphere_to_local: torch.Tensor | None = None

    @property
    def num_triangles(self) -> int:
        """Triangles ``T``."""
        return int(self.triangles.shape[0])


@dataclass(frozen=True)
class Shape:
    """One shape as it was added: a triangle mesh or an analytic sphere (read-only).

    Attributes:
        kind: ``"mesh"`` or ``"sphere"``.
        name: its label (error messages, ``torchrt info``).
        vertices: (V,3) mesh vertices, or None for a sphere.
        faces: (F,3) int64 vertex indices, or None.
        normals: (V,3) unit vertex normals, or None (face normals are used then).
        center: (3,) sphere centre, or None for a mesh.
        radius: sphere radius (0 for a mesh).
        uv: (V,2) per-vertex surface coordinates, or None.
        polar_uv: the vertex uv are local xy, turned into ``(r, phi / 2 pi)`` at a hit (disks).
        to_local: (3,3) rotation of world directions into a sphere's frame, or None (identity).
    """

    kind: str
    name: str
    vertices: torch.Tensor | None = None
    faces: torch.Tensor | None = None
    normals: torch.Tensor | None = None
    center: torch.Tensor | None = None
    radius: float = 0.0
    uv: torch.Tensor | None = None
    polar_uv: bool = False
    to_local: torch.Tensor | None = None
