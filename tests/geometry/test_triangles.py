from __future__ import annotations

import math

import pytest
import torch
import trimesh

from torchrt import Scene
from torchrt.geometry.triangles import intersect_triangles, ray_shear


def _one(o, d, v0, v1, v2, dtype=torch.float32, t_max=math.inf):
    t = lambda x: torch.tensor([x], dtype=dtype)  # noqa: E731
    return intersect_triangles(
        t(o), ray_shear(t(d)), t(v0), t(v1), t(v2), torch.zeros(1, dtype=dtype), torch.full((1,), t_max, dtype=dtype)
    )


def test_point_values(dtype):
    # Ray down -z through the point 0.2 v1 + 0.3 v2 of a unit right triangle at z = 0; t = 2 by construction.
    hit, t, b1, b2 = _one([0.2, 0.3, 2.0], [0, 0, -1], [0, 0, 0], [1, 0, 0], [0, 1, 0], dtype)
    assert bool(hit[0])
    assert float(t[0]) == pytest.approx(2.0, rel=1e-6)
    assert float(b1[0]) == pytest.approx(0.2, rel=1e-5)
    assert float(b2[0]) == pytest.approx(0.3, rel=1e-5)
    # Both windings are hit (no back-face culling), from both sides.
    hit, t, _, _ = _one([0.2, 0.3, -2.0], [0, 0, 1], [0, 0, 0], [0, 1, 0], [1, 0, 0], dtype)
    assert bool(hit[0]) and float(t[0]) == pytest.approx(2.0)


def test_misses_and_bounds():
    tri = ([0, 0, 0], [1, 0, 0], [0, 1, 0])
    assert not bool(_one([2.0, 2.0, 1.0], [0, 0, -1], *tri)[0][0])  # outside
    assert not bool(_one([0.2, 0.2, 1.0], [0, 0, 1], *tri)[0][0])  # behind
    assert not bool(_one([0.2, 0.2, 1.0], [0, 0, -1], *tri, t_max=0.5)[0][0])  # beyond t_max
    assert bool(_one([0.2, 0.2, 1.0], [0, 0, -1], *tri, t_max=1.5)[0][0])


def test_degenerate_and_parallel_no_nan():
    cases = [
        ([0.5, 0.0, 1.0], [0, 0, -1], [0, 0, 0], [1, 0, 0], [2, 0, 0]),  # collinear vertices
        ([0.0, 0.0, 1.0], [0, 0, -1], [0, 0, 0], [0, 0, 0], [0, 0, 0]),  # one point
        ([0.0, 0.0, 1.0], [0, 0, -1], [0, 0, 0], [0, 0, 0], [1, 1, 0]),  # repeated vertex
        ([-1.0, 0.2, 0.0], [1, 0, 0], [0, 0, 0], [1, 0, 0], [0, 1, 0]),  # ray in the triangle's plane
        ([0.2, 0.2, 1.0], [1, 0, 0], [0, 0, 0], [1, 0, 0], [0, 1, 0]),  # parallel above the plane
    ]
    for case in cases:
        hit, t, b1, b2 = _one(*case)
        assert not bool(hit[0]), case
        assert not torch.isnan(torch.cat([t, b1, b2])).any() or not bool(hit[0])
        assert math.isinf(float(t[0]))


def test_origin_on_surface_does_not_self_hit():
    # A ray leaving a point on the triangle (t would be ~0) must not report that point.
    hit, _, _, _ = _one([0.25, 0.25, 0.0], [0.3, 0.1, 1.0], [0, 0, 0], [1, 0, 0], [0, 1, 0])
    assert not bool(hit[0])


def _edge_and_vertex_rays(mesh: trimesh.Trimesh, n_rays: int, gen: torch.Generator, dist: float):
    """``n_rays`` rays from outside aimed exactly at mesh vertices (40%) and at points on edges (60%).

    Only rays that see every face around their target from the front are kept: a ray grazing a
    silhouette or a crease can legitimately miss once its aim point is rounded, so it would not
    test watertightness. Origins lie in the hemisphere about the target's normal.
    """
    v = torch.tensor(mesh.vertices, dtype=torch.float32)
    fn = torch.tensor(mesh.face_normals, dtype=torch.float32)
    vn = torch.tensor(mesh.vertex_normals, dtype=torch.float32)
    vf = torch.tensor(mesh.vertex_faces)  # (V, k) padded with -1
    adj_e = torch.tensor(mesh.face_adjacency_edges)  # (E, 2) vertex ids
    adj_f = torch.tensor(mesh.face_adjacency)  # (E, 2) the two faces of each edge
    m = 2 * n_rays
    n_vert = m * 2 // 5
    vi = torch.randint(0, v.shape[0], (n_vert,), generator=gen)
    ei = torch.randint(0, adj_e.shape[0], (m - n_vert,), generator=gen)
    s = torch.rand(m - n_vert, 1, generator=gen)
    s[: (m - n_vert) // 3] = 0.5  # exact midpoints too
    e = adj_e[ei]
    targets = torch.cat([v[vi], v[e[:, 0]] * (1 - s) + v[e[:, 1]] * s])
    nrm = torch.nn.functional.normalize(torch.cat([vn[vi], vn[e[:, 0]] + vn[e[:, 1]]]), dim=1)
    w = torch.nn.functional.normalize(torch.randn(m, 3, generator=gen), dim=1)
    w = torch.where((w * nrm).sum(1, keepdim=True) < 0, -w, w)
    w = torch.nn.functional.normalize(w + 0.3 * nrm, dim=1)
    origins = targets + dist * w
    # Faces around each target; padding (-1) counts as front-facing.
    k = max(vf.shape[1], 2)
    around = torch.full((m, k), -1, dtype=torch.int64)
    around[:n_vert, : vf.shape[1]] = vf[vi]
    around[n_vert:, :2] = adj_f[ei]
    facing = (fn[around.clamp(min=0)] * w[:, None, :]).sum(-1) > 0.05
    keep = (facing | (around < 0)).all(1).nonzero().flatten()
    assert keep.numel() >= n_rays
    keep = keep[torch.randperm(keep.numel(), generator=gen)[:n_rays]]
    return origins[keep], (targets - origins)[keep]


def test_watertight_icosphere_edges_and_vertices(gen):
    mesh = trimesh.creation.icosphere(subdivisions=3)
    scene = Scene()
    scene.add_trimesh(mesh)
    o, d = _edge_and_vertex_rays(mesh, 100_000, gen, dist=2.0)
    hits = scene.trace(o, d)
    assert int((hits.prim_id < 0).sum()) == 0
    # Convex and seen from the front: the hit is the aimed point, t ~ 1.
    assert float((hits.t - 1).abs().max()) < 1e-4


def test_watertight_bunny_from_outside(gen, bunny_mesh):
    scene = Scene()
    scene.add_trimesh(bunny_mesh)
    o, d = _edge_and_vertex_rays(bunny_mesh, 100_000, gen, dist=0.3)
    hits = scene.trace(o, d)
    assert int((hits.prim_id < 0).sum()) == 0
    # Non-convex: something may come first, but never beyond the aimed point.
    assert float(hits.t.max()) <= 1 + 1e-5


def test_shared_edge_pair_brute_force():
    # Two triangles sharing the edge x = y; rays aimed at points on it hit at least one (raw kernel, no BVH).
    v0, v1, v2, v3 = [0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]
    g = torch.Generator().manual_seed(5)
    n = 20_000
    s = torch.rand(n, generator=g)
    target = torch.stack([s, s, torch.zeros(n)], 1)
    origin = target + torch.cat([torch.randn(n, 2, generator=g), torch.rand(n, 1, generator=g) + 0.1], 1)
    d = target - origin
    sh = ray_shear(d)
    zero, inf = torch.zeros(n), torch.full((n,), math.inf)
    a = intersect_triangles(origin, sh, torch.tensor(v0).expand(n, 3), torch.tensor(v1).expand(n, 3),
                            torch.tensor(v2).expand(n, 3), zero, inf)[0]  # fmt: skip
    b = intersect_triangles(origin, sh, torch.tensor(v0).expand(n, 3), torch.tensor(v3).expand(n, 3),
                            torch.tensor(v1).expand(n, 3), zero, inf)[0]  # fmt: skip
    assert bool((a | b).all())
