"""The native path tracer (fused and staged) against the tensor stages it follows, lane by lane.

The same camera rays, the same sample values: the colour, the indirect part and the first-hit
G-buffer of every lane. The three compute the same estimator in float32 with their own rounding
(own polynomials for the transcendentals in the kernels, torch's in the tensor code), so a lane's
colour agrees within ``RTOL``/``ATOL``; a path may take another branch where a uniform sits within
rounding of a threshold (a lobe, Russian roulette, a grazing hit), which moves a whole lane: at most
``MAX_DIVERGED`` of them (measured: 0-2 in 10,000). The G-buffer comes from the camera ray's hit,
whose rays are bit-identical on both accelerators: equal up to rounding on every lane.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

import torchrt
from torchrt import native
from torchrt.camera import PerspectiveCamera
from torchrt.integrators.native_path import native_unavailable, resolve_shading
from torchrt.rendering.settings import RenderSettings
from torchrt.rendering.shading import Shader
from torchrt.scene import Scene, load_scene
from torchrt.scene.builtin import load_builtin
from torchrt.scene.specs import EmitterSpec

pytestmark = pytest.mark.skipif(not native.available(), reason="no C++ compiler: the tensor path is all there is")

ROOT = Path(__file__).resolve().parents[2]
RTOL, ATOL = 2e-4, 2e-6
MAX_DIVERGED = 1e-3


def _scene(name: str):
    if name == "many_lights":
        return load_builtin("many_lights", count=200, resolution=(40, 30))
    folder = ROOT / "scenes" / ("validation" if name.endswith(".xml") and name != "cornell_box.xml" else "")
    return load_scene(folder / name, resolution=[40, 30])


CASES = {
    "cornell": ("cornell_box.xml", {"sampler": "sobol", "max_depth": 6}),
    "cornell_light_only": ("cornell_box.json", {"sampler": "independent", "strategy": "light"}),
    "cornell_bsdf_only": ("cornell_box.json", {"sampler": "pmj02", "strategy": "bsdf"}),
    "spheres_area_bvh": ("two_sphere_lights.json", {"light_sampler": "bvh", "sphere_sampling": "area"}),
    "many_lights_split": ("many_lights", {"light_sampler": "bvh", "split_lights": 4, "sampler": "zsobol"}),
    "envmap_materials": ("envmap_materials.xml", {"sampler": "halton", "max_depth": 5}),
    "glossy_envmap_bvh": ("glossy_envmap.json", {"light_sampler": "bvh", "hide_emitters": True}),
    "mirror_specular_hidden": ("mirror_sphere.json", {"hide_emitters": "specular", "rr_depth": 2}),
    "mirror_regularized": ("mirror_sphere_small_light.json", {"regularize": 0.3, "sampler": "stratified"}),
    "textured": ("textured_shapes.xml", {"max_depth": 4}),
    "spot_directional": ("spot_directional.xml", {"max_depth": 3}),
    "unbounded_roulette": ("cornell_box.json", {"max_depth": -1, "rr_depth": 1}),
    "direct": ("two_sphere_lights.json", {"integrator": "direct"}),
}


def _lanes(name: str, shading: str, spp: int = 8, clamp_indirect: bool = False):
    scene_name, opts = CASES[name]
    opts = dict(opts)
    integrator = opts.pop("integrator", "path")
    scene = _scene(scene_name)
    settings = RenderSettings(spp=spp, integrator=integrator, sampler=opts.pop("sampler", "sobol"),
                              options={**opts, "shading": shading}, clamp=10.0 if clamp_indirect else None,
                              clamp_indirect_only=clamp_indirect)  # fmt: skip
    shader = Shader(scene, settings)
    n = shader.num_pixels
    pixel = torch.arange(n).repeat(spp)
    index = torch.arange(spp).repeat_interleave(n)
    jitter, lens = shader.sampler.get_2d(pixel, index, 0), shader.sampler.get_2d(pixel, index, 2)
    o, d = shader.camera.generate_rays(pixel, jitter, lens)
    o, d = o.to(scene.dtype), d.to(scene.dtype)
    ch = shader.integrator.shade(shader.context, o, d, pixel, index)
    return shader, ch


@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("shading", ["fused", "staged"])
def test_native_lanes_follow_the_tensor_stages(name, shading):
    want_shader, want = _lanes(name, "tensor")
    got_shader, got = _lanes(name, shading)
    assert want_shader.shading == "tensor" and got_shader.shading == shading
    assert sorted(got) == sorted(want)
    c_w, c_g = want["color"], got["color"]
    close = ((c_g - c_w).abs() <= ATOL + RTOL * c_w.abs()).all(1) | (c_g.isnan() & c_w.isnan()).all(1)
    diverged = float((~close).float().mean())
    assert diverged <= MAX_DIVERGED, f"{int((~close).sum())} of {len(close)} lanes differ beyond rounding"
    assert bool((c_w.abs().sum(1) > 0).any()), "the case must carry light"
    for channel in ("albedo", "normal", "depth", "position", "mesh_id", "emission"):
        torch.testing.assert_close(got[channel], want[channel], rtol=1e-5, atol=1e-5, equal_nan=True, msg=channel)


@pytest.mark.parametrize("shading", ["fused", "staged"])
def test_indirect_part_for_indirect_only_clamping(shading):
    _, want = _lanes("cornell", "tensor", clamp_indirect=True)
    _, got = _lanes("cornell", shading, clamp_indirect=True)
    assert "indirect" in got
    close = ((got["indirect"] - want["indirect"]).abs() <= ATOL + RTOL * want["indirect"].abs()).all(1)
    assert float((~close).float().mean()) <= MAX_DIVERGED
    assert bool((want["indirect"].sum(1) > 0).any())


def test_images_of_every_shading_agree_and_say_which_ran():
    scene = load_scene(ROOT / "scenes" / "cornell_box.xml", resolution=[24, 18])
    outs = {s: torchrt.render(scene, spp=8, shading=s) for s in ("tensor", "staged", "fused", "auto")}
    assert {s: o.info["shading"] for s, o in outs.items()} == {
        "tensor": "tensor", "staged": "staged", "fused": "fused", "auto": "fused"}
    for s in ("staged", "fused"):
        torch.testing.assert_close(outs[s]["color"], outs["tensor"]["color"], rtol=1e-4, atol=1e-5)
    assert outs["auto"].info["accel"] == "native" and outs["auto"].info["nonfinite"] == (0, 0, 0)


def test_shading_choice_and_its_errors(monkeypatch):
    scene = load_scene(ROOT / "scenes" / "cornell_box.xml", resolution=[8, 6])
    assert resolve_shading("auto", scene) == "fused"
    with pytest.raises(ValueError, match="unknown shading 'gpu'; available: auto, fused, staged, tensor"):
        resolve_shading("gpu", scene)
    double = Scene(dtype=torch.float64)
    double.add_sphere([0.0, 0.0, 0.0], 1.0, emitter=EmitterSpec("area", {"radiance": torch.ones(3)}))
    double.camera = PerspectiveCamera.from_look_at([0.0, 0.0, -4.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], 40.0, 8, 6)
    assert resolve_shading("auto", double) == "tensor"
    with pytest.raises(ValueError, match=r"shading='fused' cannot run: it shades float32 scenes on the CPU"):
        torchrt.render(double, spp=1, shading="fused")
    tensor_rays = load_scene(ROOT / "scenes" / "cornell_box.xml", resolution=[8, 6]).use_accel("tensor")
    assert "tensor accelerator" in str(native_unavailable(tensor_rays))
    monkeypatch.setenv("TORCHRT_NATIVE", "0")
    assert resolve_shading("auto", scene) == "tensor"
    assert torchrt.render(scene, spp=1).info["shading"] == "tensor"


def test_bad_rays_are_refused_before_the_kernel():
    shader, _ = _lanes("cornell", "fused", spp=1)
    prep = shader.context.state
    with pytest.raises(ValueError, match=r"origin must be \(N,3\) float32"):
        prep.native.shade(torch.zeros(4, 3, dtype=torch.float64), torch.ones(4, 3), shader.context.forward,
                          torch.zeros(4, dtype=torch.int64), torch.zeros(4, dtype=torch.int64), shader.sampler,
                          prep.options)  # fmt: skip
    with pytest.raises(ValueError, match="pixel and index must be"):
        prep.native.shade(torch.zeros(4, 3), torch.ones(4, 3), shader.context.forward,
                          torch.zeros(3, dtype=torch.int64), torch.zeros(4, dtype=torch.int64), shader.sampler,
                          prep.options)  # fmt: skip
