"""Geometry kernels: watertight triangles, robust spheres and slabs, origin offsetting, the BVH and its traversal."""

from torchrt.geometry.bounds import box_area, safe_reciprocal, slab_test
from torchrt.geometry.bvh import BVH, build_bvh
from torchrt.geometry.offset import offset_ray_origin, spawn_rays, spawn_rays_to
from torchrt.geometry.spheres import intersect_spheres, sphere_uv
from torchrt.geometry.traversal import TraversalData, traverse
from torchrt.geometry.triangles import intersect_triangles, ray_shear

__all__ = [
    "BVH",
    "TraversalData",
    "box_area",
    "build_bvh",
    "intersect_spheres",
    "intersect_triangles",
    "offset_ray_origin",
    "ray_shear",
    "safe_reciprocal",
    "slab_test",
    "spawn_rays",
    "spawn_rays_to",
    "sphere_uv",
    "traverse",
]
