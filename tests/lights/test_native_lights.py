"""The native light set (csrc/lights.h) against the tensor light set it follows, lane by lane.

Triangle, sphere (cone and area), point, spot and directional lights, a constant environment and an
environment map; the uniform, power and light BVH selectors, and adaptive splitting: light samples,
the emission a BSDF-sampled ray finds (hit or escape) and its pdf, and the selection pmf. Both
compute in float32 (the selection pmfs in float64) with different transcendental functions, so
values agree to float32 rounding: within ``RTOL``/``ATOL`` on 99.5% of the values and within 50
times that on all. A discrete choice (the light, validity) may differ where a uniform sits within
rounding of a threshold: at most 1 lane in 2,000 (measured: none).

One exception, measured and explained: samples of the environment maps concentrate on their
suns, where the bilinear radiance climbs by a factor 10^5 within one texel, so the float32 ulp of
the texel coordinates (2e-6 at row 30) by which the two atan2/acos implementations differ moves the
radiance by up to several percent. There the radiance is held within ``RTOL`` on 98% of the lanes,
and on every lane within ``RTOL`` plus 2e-4 times the spread of the texels around the lookup (an
error of 2e-4 texels in the coordinates, about 100 ulps).
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from torchrt import native
from torchrt.lights.envmap import EnvironmentMap
from torchrt.lights.lightset import LightSet
from torchrt.lights.native import NativeLights
from torchrt.scene import load_scene
from torchrt.scene.builtin import load_builtin

pytestmark = pytest.mark.skipif(not native.available(), reason="no C++ compiler: the tensor path is all there is")

ROOT = Path(__file__).resolve().parents[2]
RTOL, ATOL = 5e-5, 1e-6
MAX_FLIPPED = 1 / 2000


def _scene(name: str):
    if name == "many_lights":
        return load_builtin("many_lights", count=300, resolution=(16, 12))
    if name.endswith(".xml"):
        return load_scene(ROOT / "scenes" / "validation" / name, resolution=[16, 12])
    return load_scene(ROOT / "scenes" / name, resolution=[16, 12])


CASES = [
    ("cornell_box.json", "uniform", "cone", 1), ("cornell_box.json", "power", "cone", 1),
    ("cornell_box.json", "bvh", "cone", 1), ("two_sphere_lights.json", "power", "cone", 1),
    ("two_sphere_lights.json", "bvh", "area", 1), ("sphere_lights.xml", "bvh", "cone", 1),
    ("spot_directional.xml", "power", "cone", 1), ("point_light.xml", "uniform", "cone", 1),
    ("envmap_materials.xml", "power", "cone", 1), ("envmap_materials.xml", "bvh", "cone", 1),
    ("glossy_envmap.json", "bvh", "cone", 1), ("many_lights", "bvh", "cone", 1), ("many_lights", "bvh", "cone", 8),
    ("two_sphere_lights.json", "bvh", "cone", 4), ("envmap_materials.xml", "bvh", "cone", 4),
]  # fmt: skip


def _close(got, want, what, mask=None, rtol=RTOL, atol=ATOL, share=0.995, loose=50.0):
    """Within ``(atol, rtol)`` on ``share`` of the values and within ``loose`` times that everywhere."""
    if mask is not None:
        got, want = got[mask], want[mask]
    err = (got.double() - want.double()).abs()
    bound = atol + rtol * want.double().abs()
    if err.numel() == 0:
        return
    tight, worst = float((err <= bound).double().mean()), float((err / bound).max())
    assert tight >= share and worst <= loose, f"{what}: {tight:.2%} within tolerance, worst {worst:.1f}x it"


def _envmap_slack(lights, d):
    """2e-4 times the spread (max - min) of each direction's 4x4 texel neighbourhood, summed over the maps."""
    slack = torch.zeros(d.shape[0])
    for env in lights.environments:
        if not isinstance(env, EnvironmentMap):
            continue
        h, w = env.resolution
        local = torch.nn.functional.normalize(d, dim=1)
        local = local if env.rotation is None else local @ env.rotation
        uv = EnvironmentMap.direction_to_uv(local)
        u = uv[:, 0] - 0.5 / w
        px = ((u - torch.floor(u)) * w).long().clamp(0, w - 1)
        py = (uv[:, 1] * (h - 1)).long().clamp(0, h - 2)
        rows = (py[:, None] + torch.arange(-1, 3)[None, :]).clamp(0, h - 1)
        cols = (px[:, None] + torch.arange(-1, 3)[None, :]) % w
        texels = env.image.amax(2)[rows[:, :, None], cols[:, None, :]].reshape(d.shape[0], -1) * env.scale
        slack = slack + 2e-4 * (texels.amax(1) - texels.amin(1))
    return slack[:, None]


def _points(scene, n, gen):
    lo, hi = scene.bounds()
    p = lo + (hi - lo) * torch.rand(n, 3, generator=gen)
    nrm = torch.nn.functional.normalize(torch.randn(n, 3, generator=gen), dim=1)
    nrm[::5] = 0.0  # no normal
    return p, nrm


@pytest.mark.parametrize(("scene_name", "selector", "spheres", "split"), CASES)
def test_light_samples_follow_the_tensor_light_set(scene_name, selector, spheres, split):
    scene = _scene(scene_name)
    lights = LightSet(scene, light_sampler=selector, sphere_sampling=spheres)
    if split > 1:
        lights = lights.with_split(split)
    nat = NativeLights(lights)
    gen = torch.Generator().manual_seed(len(scene_name) * 7 + split)
    n = 3000
    p, nrm = _points(scene, n, gen)
    u_sel, u = torch.rand(n, generator=gen), torch.rand(n, 2, generator=gen)
    want, own_t = lights.sample_li_split(p, nrm, u_sel, u)
    got, own_n = nat.sample_li_split(p, nrm, u_sel, u)
    assert torch.equal(own_t, own_n), "the occupied slots differ"
    same = (want.valid == got.valid) & (want.delta == got.delta) & ((want.wi - got.wi).abs().amax(1) < 1e-3)
    assert (~same).float().mean() <= MAX_FLIPPED, f"{int((~same).sum())} of {len(same)} samples chose differently"
    assert bool(want.valid.any())
    _close(got.wi, want.wi, "direction", same, atol=5e-5)
    if any(isinstance(e, EnvironmentMap) for e in lights.environments):
        env = ~got.finite & ~got.delta & same
        _close(got.radiance, want.radiance, "radiance (environment map)", env, share=0.98, loose=1e30)
        slack = _envmap_slack(lights, got.wi[env])
        assert bool(((got.radiance[env] - want.radiance[env]).abs() <= ATOL + RTOL * want.radiance[env].abs()
                     + slack).all()), "environment map radiance beyond its texel slack"  # fmt: skip
        _close(got.radiance, want.radiance, "radiance", same & ~env)
    else:
        _close(got.radiance, want.radiance, "radiance", same)
    _close(got.pdf, want.pdf, "pdf", same, rtol=2e-4)
    _close(got.point, want.point, "point", same, atol=1e-5)
    assert torch.equal(got.finite[same], want.finite[same])


@pytest.mark.parametrize(("scene_name", "selector", "spheres", "split"), CASES)
def test_emission_and_its_pdf_follow_the_tensor_light_set(scene_name, selector, spheres, split):
    """Rays from random points in random directions: what they hit (or escape to), its radiance and pdf."""
    scene = _scene(scene_name)
    lights = LightSet(scene, light_sampler=selector, sphere_sampling=spheres)
    if split > 1:
        lights = lights.with_split(split)
    nat = NativeLights(lights)
    gen = torch.Generator().manual_seed(11 + split)
    n = 3000
    p, nrm = _points(scene, n, gen)
    # aim half the rays at sampled light points, so that hits on emitters are frequent
    s = lights.sample_li(p, nrm, torch.rand(n, generator=gen), torch.rand(n, 2, generator=gen)) if split == 1 else None
    d = torch.nn.functional.normalize(torch.randn(n, 3, generator=gen), dim=1)
    if s is not None:
        d = torch.where((torch.arange(n) % 2 == 0)[:, None] & s.valid[:, None], s.wi, d)
    hits = scene.trace(p, d)
    si = scene.interaction(p, d, hits)
    want = lights.hit_emission(hits.prim_id, si.p, si.n, d, p, nrm)
    got = nat.hit_emission(hits.prim_id, si.p, si.n, d, p, nrm)
    _close(got[0], want[0], "hit radiance")
    _close(got[1], want[1], "hit pdf", rtol=2e-4)
    if lights.has_environment:
        want_e, got_e = lights.escape_emission(d, p, nrm), nat.escape_emission(d, p, nrm)
        _close(got_e[0], want_e[0], "escape radiance", rtol=2e-4, share=0.995, loose=1e30)
        slack = _envmap_slack(lights, d)
        assert bool(((got_e[0] - want_e[0]).abs() <= ATOL + 2e-4 * want_e[0].abs() + slack).all())
        _close(got_e[1], want_e[1], "escape pdf", rtol=2e-4)
    light = torch.randint(-1, lights.count, (n,), generator=gen)
    _close(nat.selection_pmf(p, nrm, light), lights.selection_pmf(p, nrm, light), "selection pmf", rtol=1e-5)


def test_bad_arguments_are_refused():
    nat = NativeLights(LightSet(_scene("cornell_box.json")))
    with pytest.raises(ValueError, match=r"u must be \(4, 2\)"):
        nat.sample_li(torch.zeros(4, 3), torch.zeros(4, 3), torch.zeros(4), torch.zeros(4, 3))
    with pytest.raises(native.NativeError, match="light index out of range"):
        nat.selection_pmf(torch.zeros(2, 3), torch.zeros(2, 3), torch.tensor([0, 99]))
