"""The 1.3M-triangle mesh of the benchmark, checked for correctness (slow: `make test-slow`)."""

from __future__ import annotations

import pytest
import torch
import trimesh

from torchrt import Scene
from torchrt.testing import brute_force_closest_hit


@pytest.mark.slow
def test_icosphere8_bvh_equals_brute_force_and_sphere():
    mesh = trimesh.creation.icosphere(subdivisions=8)  # 1,310,720 triangles inscribed in the unit sphere
    scene = Scene()
    scene.add_trimesh(mesh, smooth=False)
    scene.build()
    bvh = scene.bvh
    assert sorted(bvh.order.tolist()) == list(range(len(mesh.faces)))
    assert int(bvh.count.max()) <= scene.leaf_size
    g = torch.Generator().manual_seed(8)
    n = 20_000
    o = torch.nn.functional.normalize(torch.randn(n, 3, generator=g), dim=1) * 3
    target = torch.nn.functional.normalize(torch.randn(n, 3, generator=g), dim=1) * 0.9 * torch.rand(n, 1, generator=g)
    d = target - o  # aimed at points inside the sphere
    hits = scene.trace(o, d)
    # Analytic unit sphere: every ray aimed inside hits, at the sphere's distance up to the tessellation error.
    a, b = (d * d).sum(1), (o * d).sum(1)
    t_sphere = (-b - torch.sqrt(b * b - a * ((o * o).sum(1) - 1))) / a
    assert bool((hits.prim_id >= 0).all())
    assert float(((hits.t - t_sphere) * d.norm(dim=1)).abs().max()) < 1e-3
    # Brute force over all 1.3M triangles for a subset of the rays.
    tri = torch.tensor(mesh.vertices, dtype=torch.float32)[torch.tensor(mesh.faces)]
    t, pid, _ = brute_force_closest_hit(o[:150], d[:150], tri)
    assert torch.equal(hits.prim_id[:150], pid)
    torch.testing.assert_close(hits.t[:150], t, rtol=1e-6, atol=0)
    assert torch.equal(scene.occluded(o, d), hits.prim_id >= 0)
