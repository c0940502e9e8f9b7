"""Non-finite samples: counted per channel, dropped whole, reported; none on clean scenes.

A light whose radiance is NaN (or infinite in one channel) cannot come from a scene file (the loader
refuses it), so the tests build it in code: every sample of a pixel that sees the light directly
comes out non-finite, and the count must be exactly those samples, per channel.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

import torchrt
from torchrt.camera import PerspectiveCamera
from torchrt.scene import Scene, load_scene
from torchrt.scene.specs import EmitterSpec, parse_material

ROOT = Path(__file__).resolve().parents[2]


def _scene(radiance: list[float]) -> Scene:
    scene = Scene()
    scene.add_sphere([0.0, 0.0, 0.0], 1.0, material=parse_material({"type": "diffuse"}, "ball"))
    scene.add_sphere([0.0, 1.6, 0.0], 0.4, emitter=EmitterSpec("area", {"radiance": torch.tensor(radiance)}))
    scene.camera = PerspectiveCamera.from_look_at([0.0, 0.5, -5.0], [0.0, 0.5, 0.0], [0.0, 1.0, 0.0], 50.0, 24, 18)
    return scene


@pytest.mark.parametrize("shading", ["fused", "tensor"])
@pytest.mark.parametrize(("radiance", "channels"), [
    ([float("nan")] * 3, (True, True, True)), ([float("inf"), 1.0, 1.0], (True, False, False)),
])  # fmt: skip
def test_a_non_finite_light_is_counted_and_dropped(shading, radiance, channels):
    spp = 4
    out = torchrt.render(_scene(radiance), spp=spp, shading=shading, max_depth=1, light_sampler="uniform")
    seen = int((out["mesh_id"] == 1).sum())  # pixels whose samples all see the light first (sample 0's hit)
    assert seen > 0
    expect = tuple(spp * seen if c else 0 for c in channels)
    assert out.info["nonfinite"] == expect
    per_pixel = out["nonfinite"][0, 0 if channels[0] else 1]
    assert int(per_pixel.sum()) == spp * seen and int(per_pixel.max()) == spp
    assert bool(torch.isfinite(out["color"]).all())
    assert float(out["color"][0, :, out["mesh_id"][0, 0] == 1].abs().max()) == 0.0  # dropped whole: black


@pytest.mark.parametrize("shading", ["fused", "tensor"])
def test_light_sampling_of_a_non_finite_light_drops_the_samples_that_use_it(shading):
    """Next-event estimation towards a NaN light from the lit ball: the samples that pick it are dropped."""
    out = torchrt.render(_scene([float("nan")] * 3), spp=2, shading=shading, max_depth=2, hide_emitters=True,
                         light_sampler="uniform")
    r, g, b = out.info["nonfinite"]
    assert r == g == b
    assert bool(torch.isfinite(out["color"]).all())
    # the only light is chosen at every vertex; the ball's points that face it sample it validly (measured:
    # 26 of the 180 ball samples), and no sample can count twice
    ball = int((out["mesh_id"] == 0).sum())
    assert 0 < r <= 2 * (ball + int((out["mesh_id"] == 1).sum())) * 1.1


@pytest.mark.parametrize(
    "name", ["cornell_box.xml", "two_sphere_lights.json", "glossy_envmap.json", "mirror_sphere.json"]
)
def test_clean_scenes_drop_nothing(name):
    for shading in ("fused", "tensor"):
        out = torchrt.render(load_scene(ROOT / "scenes" / name, resolution=[32, 24]), spp=8, shading=shading)
        assert out.info["nonfinite"] == (0, 0, 0), (name, shading)
        assert int(out["nonfinite"].sum()) == 0
