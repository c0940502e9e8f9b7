"""Splitting in next-event estimation (several light samples per vertex by the light BVH's split cut).

Unbiased: a furnace with a closed-form answer, and a per-pixel z-test against the one-light render;
the pmf a BSDF-sampled hit is MIS-weighted with is the one the light sample was drawn with; the
option is checked; and splitting lowers the variance per vertex on many lights.
"""

from __future__ import annotations

import pytest
import torch
import trimesh

from torchrt import render
from torchrt.camera import PerspectiveCamera
from torchrt.lights.lightset import LightSet
from torchrt.scene import Scene
from torchrt.scene.builtin import load_builtin
from torchrt.scene.specs import parse_emitter, parse_material
from torchrt.testing.ztest import pixel_ztest


def _inside_sphere(albedo: float, radiance: float, res: int = 10) -> Scene:
    """A closed, inward-facing, fully emissive diffuse polyhedron (320 triangle lights) seen from its centre."""
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    scene = Scene()
    scene.add_mesh(
        torch.as_tensor(mesh.vertices.copy()), torch.as_tensor(mesh.faces.copy())[:, [0, 2, 1]],
        material=parse_material({"type": "diffuse", "reflectance": albedo}, "m"),
        emitter=parse_emitter({"type": "area", "radiance": radiance}, "e", allowed=("area",)),
    )  # fmt: skip
    scene.camera = PerspectiveCamera.from_look_at([0, 0, 0], [0, 0, -1], [0, 1, 0], 60.0, res, res)
    return scene


@pytest.mark.parametrize(("split_lights", "threshold"), [(4, 0.0), (8, 0.9)])
def test_furnace_with_splitting(split_lights: int, threshold: float) -> None:
    scene = _inside_sphere(0.5, 1.0)
    out = render(scene, spp=32, integrator="path", max_depth=5, light_sampler="bvh", split_lights=split_lights,
                 split_threshold=threshold)  # fmt: skip
    expected = 1.0 * (1 - 0.5**5) / (1 - 0.5)
    assert abs(float(out["color"].mean()) / expected - 1) < 0.01


def test_splitting_agrees_with_one_light_sample_per_pixel() -> None:
    """z-test of two independent 384-spp path-traced renders of 64 sphere lights over a floor (MIS on; the lights
    hidden from the camera, whose pixel-footprint noise would hide the variance of the lighting)."""
    scene = load_builtin("many_lights", count=64, resolution=(16, 12))
    kw = {"spp": 384, "integrator": "path", "max_depth": 3, "sampler": "independent", "light_sampler": "bvh",
          "hide_emitters": True}
    one = render(scene, seed=1, **kw)
    split = render(scene, seed=2, split_lights=8, **kw)
    result = pixel_ztest(one["color"], one["variance"], split["color"], split["variance"])
    assert result.passed(min_fraction=0.98), result.summary()
    # and it did lower the variance
    assert float(split["variance"].mean()) < 0.7 * float(one["variance"].mean())


def test_a_bsdf_hit_is_weighted_with_the_pmf_the_light_sample_used() -> None:
    scene = load_builtin("many_lights", count=300, resolution=(8, 6))
    lights = LightSet(scene, light_sampler="bvh", split_lights=6, split_threshold=0.5)
    g = torch.Generator().manual_seed(0)
    p = torch.cat([torch.rand(256, 1, generator=g) * 7 - 3.5, torch.zeros(256, 1), torch.rand(256, 1, generator=g) * 7
                   - 3.5], 1)  # fmt: skip
    n = torch.tensor([[0.0, 1.0, 0.0]]).expand(256, 3)
    ls, owner = lights.sample_li_split(p, n, torch.rand(256, generator=g), torch.rand(256, 2, generator=g))
    assert torch.equal(owner, owner.sort().values) and int(torch.bincount(owner).max()) > 1
    assert int(torch.bincount(owner, minlength=256).max()) <= 6
    # the pdf a BSDF-sampled ray through each sampled point is scored with equals the sample's own pdf
    prim = torch.full((owner.numel(),), -1, dtype=torch.int64)
    light_prims = (lights.light_of_prim >= 0).nonzero().flatten()
    prim_of_light = torch.full((lights.count,), -1, dtype=torch.int64)
    prim_of_light[lights.light_of_prim[light_prims]] = light_prims
    ok = ls.valid
    chosen = _light_index(lights, ls.point, owner)
    prim[ok] = prim_of_light[chosen[ok]]
    _, pdf_hit = lights.hit_emission(prim[ok], ls.point[ok], ls.normal[ok], ls.wi[ok], p[owner][ok], n[owner][ok])
    torch.testing.assert_close(pdf_hit, ls.pdf[ok], rtol=2e-4, atol=0.0)


def _light_index(lights: LightSet, point: torch.Tensor, owner: torch.Tensor) -> torch.Tensor:
    """The sphere light each sampled point lies on (nearest centre)."""
    del owner
    d = torch.cdist(point.double(), lights.sph_center.double())
    return lights.offsets[1] + d.argmin(1)


@pytest.mark.parametrize(
    ("options", "message"),
    [({"split_lights": 4, "light_sampler": "power"}, "needs light_sampler='bvh'"),
     ({"split_lights": 0, "light_sampler": "bvh"}, "split_lights must be an integer in 1..64"),
     ({"split_lights": 2.5, "light_sampler": "bvh"}, "split_lights must be an integer"),
     ({"split_lights": 4, "light_sampler": "bvh", "split_threshold": 1.5}, r"split_threshold must be in \[0, 1\]")],
)  # fmt: skip
def test_splitting_options_are_checked(options: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        render(load_builtin("many_lights", count=16, resolution=(4, 3)), spp=1, integrator="direct", **options)


def test_one_split_light_is_the_plain_light_bvh() -> None:
    scene = load_builtin("many_lights", count=40, resolution=(8, 6))
    a = render(scene, spp=2, integrator="direct", light_sampler="bvh", seed=3)["color"]
    b = render(scene, spp=2, integrator="direct", light_sampler="bvh", split_lights=1, seed=3)["color"]
    assert torch.equal(a, b)


def test_splitting_lowers_the_variance_per_sample_on_many_lights_by_the_measured_factor() -> None:
    """Equal samples on 1,024 lights: 8 lights per vertex have 3.08 +- 0.07 times less variance than one (seeds
    5-12, 48x36, 8 spp); the band is about 5 of those standard deviations. Whether that pays at equal time is
    measured by benchmarks/bench_nee_splitting.py (``--check``), not here: wall clock does not belong in a test."""
    scene = load_builtin("many_lights", count=1024, resolution=(48, 36))
    kw = {"spp": 8, "integrator": "direct", "sampler": "independent", "light_sampler": "bvh", "hide_emitters": True}
    var = {k: float(render(scene, seed=5, split_lights=k, **kw)["variance"].mean()) for k in (1, 8)}
    assert 2.7 < var[1] / var[8] < 3.5, var
