from __future__ import annotations

import pytest
import torch

from torchrt import Scene
from torchrt.geometry.traversal import traverse
from torchrt.testing import brute_force_closest_hit

#: Every oracle test runs on both accelerators; float64 scenes have only the tensor traversal.
PATHS = [
    pytest.param(torch.float32, "native", id="f32-native"),
    pytest.param(torch.float32, "tensor", id="f32-tensor"),
    pytest.param(torch.float64, "tensor", id="f64-tensor"),
]


def _soup(gen, n_tri=400, n_sph=12, dtype=torch.float32, accel="auto"):
    v0 = torch.rand(n_tri, 3, generator=gen, dtype=dtype) * 4 - 2
    tri = v0[:, None, :] + (torch.rand(n_tri, 2, 3, generator=gen, dtype=dtype) - 0.5) * 1.5
    tri = torch.cat([v0[:, None], tri], 1)
    centers = torch.rand(n_sph, 3, generator=gen, dtype=dtype) * 4 - 2
    radii = torch.rand(n_sph, generator=gen, dtype=dtype) * 0.3 + 0.05
    scene = Scene(dtype=dtype, leaf_size=4, accel=accel)
    scene.add_mesh(tri.reshape(-1, 3), torch.arange(3 * n_tri).reshape(-1, 3))
    for c, r in zip(centers, radii, strict=True):
        scene.add_sphere(c, float(r))
    return scene, tri, centers, radii


def _rays(gen, n, dtype=torch.float32):
    o = torch.randn(n, 3, generator=gen, dtype=dtype) * 3
    target = torch.rand(n, 3, generator=gen, dtype=dtype) * 4 - 2
    return o, target - o


@pytest.mark.parametrize("leaf_size", [1, 4, 8])
@pytest.mark.parametrize(("dtype", "accel"), PATHS)
def test_closest_hit_equals_brute_force_soup(gen, dtype, accel, leaf_size):
    scene, tri, centers, radii = _soup(gen, dtype=dtype, accel=accel)
    scene.leaf_size = leaf_size
    o, d = _rays(gen, 3000, dtype)
    hits = scene.trace(o, d)
    t, pid, uv = brute_force_closest_hit(o, d, tri, centers, radii)
    assert float((pid >= 0).double().mean()) > 0.4, float((pid >= 0).double().mean())
    assert torch.equal(hits.prim_id, pid)
    hit = pid >= 0
    torch.testing.assert_close(hits.t[hit], t[hit], rtol=1e-6, atol=0)
    tri_hit = hit & (pid < tri.shape[0])
    torch.testing.assert_close(hits.uv[tri_hit], uv[tri_hit])
    assert not torch.isnan(hits.t).any() and not torch.isnan(hits.uv).any()


@pytest.mark.parametrize("accel", ["native", "tensor"])
def test_occlusion_with_per_ray_t_max(gen, accel):
    scene, tri, centers, radii = _soup(gen, accel=accel)
    o, d = _rays(gen, 3000)
    t, pid, _ = brute_force_closest_hit(o, d, tri, centers, radii)
    # Half the rays stop just short of their closest hit, half just beyond it; misses get random limits.
    factor = torch.where(torch.arange(3000) % 2 == 0, 0.999, 1.001)
    t_max = torch.where(pid >= 0, t * factor, torch.rand(3000, generator=gen) * 10)
    occ = scene.occluded(o, d, t_max)
    expect = (pid >= 0) & (t < t_max)
    assert torch.equal(occ, expect)


@pytest.mark.parametrize("accel", ["native", "tensor"])
def test_bunny_closest_and_any_hit(gen, bunny_mesh, accel):
    scene = Scene(accel=accel)
    scene.add_trimesh(bunny_mesh)
    lo, hi = scene.bounds()
    n = 1500
    target = lo + (hi - lo) * torch.rand(n, 3, generator=gen)
    o = target + torch.nn.functional.normalize(torch.randn(n, 3, generator=gen), dim=1) * 0.4
    d = target - o
    hits = scene.trace(o, d)
    tri = torch.tensor(bunny_mesh.vertices, dtype=torch.float32)[torch.tensor(bunny_mesh.faces)]
    t, pid, _ = brute_force_closest_hit(o, d, tri)
    assert float((pid >= 0).double().mean()) > 0.3
    assert torch.equal(hits.prim_id, pid)
    torch.testing.assert_close(hits.t[pid >= 0], t[pid >= 0], rtol=1e-6, atol=0)
    assert torch.equal(scene.occluded(o, d), pid >= 0)


def test_batch_size_and_order_invariance(gen):
    scene, _, _, _ = _soup(gen)
    o, d = _rays(gen, 2000)
    data = scene.traversal_data
    inf, zero = torch.full((2000,), float("inf")), torch.zeros(2000)
    ref = traverse(data, o, d, zero, inf)
    small = traverse(data, o, d, zero, inf, batch_size=37)
    perm = torch.randperm(2000, generator=gen)
    shuffled = traverse(data, o[perm], d[perm], zero, inf)
    for a, b, c in zip(ref, small, shuffled, strict=True):
        assert torch.equal(a, b)
        assert torch.equal(a[perm], c)


def test_compiled_step_equals_eager(gen):
    scene, _, _, _ = _soup(gen, n_tri=200, n_sph=4)
    o, d = _rays(gen, 4096)
    data = scene.traversal_data
    inf, zero = torch.full((4096,), float("inf")), torch.zeros(4096)
    for any_hit in (False, True):
        eager = traverse(data, o, d, zero, inf, any_hit=any_hit, compile=False)
        compiled = traverse(data, o, d, zero, inf, any_hit=any_hit, compile=True)
        assert torch.equal(eager[1], compiled[1])
        torch.testing.assert_close(eager[0], compiled[0], rtol=1e-6, atol=0)
