from __future__ import annotations

import math

import pytest
import torch

from torchrt import Scene
from torchrt.geometry.bounds import box_area, safe_reciprocal, slab_test
from torchrt.geometry.offset import offset_ray_origin, spawn_rays, spawn_rays_to
from torchrt.geometry.spheres import intersect_spheres, sphere_uv


def _sphere(o, d, c, r, dtype=torch.float64, t_min=0.0, t_max=math.inf):
    t = lambda x: torch.tensor([x], dtype=dtype)  # noqa: E731
    return intersect_spheres(t(o), t(d), t(c), t(r), t(t_min), t(t_max))


def test_sphere_outside_inside_tangent_miss(dtype):
    hit, t = _sphere([0, 0, -5], [0, 0, 1], [0, 0, 0], 1.0, dtype)
    assert bool(hit[0]) and float(t[0]) == pytest.approx(4.0)
    hit, t = _sphere([0, 0, 0], [0, 0, 2], [0, 0, 0], 1.0, dtype)  # from inside, unnormalised d
    assert bool(hit[0]) and float(t[0]) == pytest.approx(0.5)
    hit, t = _sphere([0, 2, -5], [0, 0, 1], [0, 0, 0], 1.0, dtype)
    assert not bool(hit[0]) and math.isinf(float(t[0]))
    hit, t = _sphere([0, 0, 5], [0, 0, 1], [0, 0, 0], 1.0, dtype)  # behind
    assert not bool(hit[0])
    hit, t = _sphere([0, 0, -5], [0, 0, 1], [0, 0, 0], 1.0, dtype, t_max=3.0)
    assert not bool(hit[0])


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
def test_sphere_precision_small_and_far(scale):
    # A small sphere far away: the naive b^2 - 4ac loses it in float32; exact answer in float64.
    o, d, c, r = [0.0, 0.0, -1e4 * scale], [0.0, 0.0, 1.0], [0.0, 0.3 * scale * 1e-3, 0.0], 1e-3 * scale
    hit, t = _sphere(o, d, c, r, torch.float32)
    expected = 1e4 * scale - math.sqrt(r * r - (0.3 * scale * 1e-3) ** 2)
    assert bool(hit[0])
    assert float(t[0]) == pytest.approx(expected, rel=1e-6)


def test_sphere_uv():
    uv = sphere_uv(torch.tensor([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [0, 0, -1.0]]))
    assert torch.allclose(uv, torch.tensor([[0.0, 0.5], [0.25, 0.5], [0.0, 0.0], [0.0, 1.0]]), atol=1e-6)


def test_slab_zero_components_no_nan():
    lo, hi = torch.zeros(1, 3), torch.ones(1, 3)
    cases = [
        ([0.5, 0.5, -1.0], [0.0, 0.0, 1.0], True),  # two zero components, inside both slabs
        ([2.0, 0.5, -1.0], [0.0, 0.0, 1.0], False),  # outside the x slab, parallel to it
        ([0.5, 0.5, -1.0], [-0.0, 0.0, 1.0], True),  # negative zero
        ([0.0, 0.5, -1.0], [0.0, 0.0, 1.0], True),  # exactly on the x = lo face plane
        ([0.5, 0.5, 0.5], [0.0, 0.0, 0.0], True),  # zero direction inside the box
        ([0.5, 0.5, 2.0], [0.0, 0.0, 1.0], False),  # behind
    ]
    for o, d, expect in cases:
        inv = safe_reciprocal(torch.tensor([d]))
        hit, near = slab_test(torch.tensor([o]), inv, lo, hi, torch.zeros(1), torch.full((1,), math.inf))
        assert bool(hit[0]) == expect, (o, d)
        assert not torch.isnan(near).any()
    assert float(box_area(torch.zeros(3), torch.tensor([1.0, 2.0, 3.0]))) == pytest.approx(22.0)
    assert float(box_area(torch.ones(3), torch.zeros(3))) == 0.0  # empty box


def test_offset_moves_along_normal_and_scales():
    p = torch.tensor([[1e-6, 0.0, 0.0], [1.0, 1.0, 1.0], [1e5, -1e5, 3.0]])
    n = torch.nn.functional.normalize(torch.tensor([[1.0, 0, 0], [1.0, 1.0, 1.0], [0.0, -1.0, 0.0]]), dim=1)
    q = offset_ray_origin(p, n)
    step = ((q - p) * n).sum(1)
    assert bool((step > 0).all())
    # Relative, not absolute: the offset grows with the coordinates' magnitude.
    assert float(step[2]) > 100 * float(step[1])


@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e3, 1e5])
def test_spawned_rays_do_not_self_intersect(scale, gen):
    # Bounce rays leaving hits on a big quad and on a sphere, at every scene scale: no re-hit of the start surface.
    scene = Scene()
    quad = torch.tensor([[-1.0, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]]) * scale
    scene.add_mesh(quad, torch.tensor([[0, 1, 2], [0, 2, 3]]))
    scene.add_sphere([0.0, 0.5 * scale, 0.0], 0.25 * scale)
    n = 4000
    o = (torch.rand(n, 3, generator=gen) * 2 - 1) * scale * torch.tensor([0.9, 0, 0.9]) + torch.tensor(
        [0, 3.0 * scale, 0]
    )
    o[: n // 2, 0] = o[: n // 2, 0] * 0.05  # half aimed at the sphere
    d = torch.tensor([0.0, -1.0, 0.0]).expand(n, 3).contiguous()
    hits = scene.trace(o, d)
    si = scene.interaction(o, d, hits)
    assert bool(si.valid.all())
    # Reflect about the normal (leaving the surface), spawn, trace again.
    refl = d - 2 * (d * si.n).sum(1, keepdim=True) * si.n
    jitter = torch.randn(n, 3, generator=gen) * 0.3
    out_dir = torch.nn.functional.normalize(refl + jitter, dim=1)
    out_dir = torch.where(((out_dir * si.n).sum(1, keepdim=True) > 0), out_dir, refl)
    o2, d2 = spawn_rays(si.p, si.n, out_dir)
    hits2 = scene.trace(o2, d2)
    same = hits2.prim_id == hits.prim_id
    assert int(same.sum()) == 0
    # Shadow rays between two surface points offset at both ends are unoccluded when nothing lies between.
    target = si.p.roll(1, 0)
    n_t = si.n.roll(1, 0)
    visible = ((target - si.p) * si.n).sum(1) > 0
    o3, d3, tmax = spawn_rays_to(si.p, si.n, target, n_t)
    occ = scene.occluded(o3, d3, tmax)
    both_on_quad = (hits.prim_id < 2) & (hits.prim_id.roll(1, 0) < 2)
    assert int((occ & both_on_quad).sum()) == 0
    assert not torch.isnan(d3[visible]).any()
