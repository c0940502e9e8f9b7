"""Spot and directional lights: Mitsuba 3's falloff, the scene formats, and every light sampler."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

import torchrt
from torchrt.lights.lightset import LightSet, spot_falloff
from torchrt.scene.specs import SpecError, parse_emitter

ROOT = Path(__file__).resolve().parents[2]
XML = ROOT / "scenes" / "validation" / "spot_directional.xml"


def test_falloff_is_mitsubas_linear_ramp_in_angle():
    cutoff, beam = torch.tensor(math.radians(20.0)), torch.tensor(math.radians(15.0))
    angles = torch.tensor([0.0, 10.0, 15.0, 17.5, 19.9, 20.0, 60.0], dtype=torch.float64)
    got = spot_falloff(torch.cos(torch.deg2rad(angles)), cutoff.double(), beam.double())
    want = torch.tensor([1.0, 1.0, 1.0, 0.5, 0.1 / 5, 0.0, 0.0], dtype=torch.float64)
    torch.testing.assert_close(got, want, rtol=1e-6, atol=1e-6)
    everywhere = spot_falloff(torch.tensor([-1.0, 0.0, 1.0]), torch.tensor(math.pi), torch.tensor(math.pi))
    assert torch.equal(everywhere, torch.ones(3))  # a point light


def test_native_format_keys_defaults_and_errors():
    spot = parse_emitter({"type": "spot", "position": [0, 2, 0], "target": [0, 0, 0]}, "emitters[0]")
    assert spot.params["cutoff_angle"] == 20.0 and spot.params["beam_width"] == 15.0
    torch.testing.assert_close(spot.params["direction"], torch.tensor([0.0, -1.0, 0.0], dtype=torch.float64))
    sun = parse_emitter({"type": "directional", "direction": [0, -2, 0], "irradiance": 3}, "emitters[1]")
    torch.testing.assert_close(sun.params["direction"], torch.tensor([0.0, -1.0, 0.0], dtype=torch.float64))
    for bad, message in (
        ({"type": "spot"}, "emitters.0.position: a spot light needs a position"),
        ({"type": "spot", "position": [0, 0, 0], "direction": [0, 0, 0]}, "a direction must not be zero"),
        ({"type": "spot", "position": [0, 0, 0], "cutoff_angle": 10, "beam_width": 12}, "beam_width"),
        ({"type": "spot", "position": [0, 0, 0], "target": [1, 0, 0], "direction": [1, 0, 0]}, "not both"),
        ({"type": "directional", "power": 2}, "unknown key"),
    ):
        with pytest.raises(SpecError, match=message):
            parse_emitter(bad, "emitters.0")


@pytest.fixture(scope="module")
def scene():
    return torchrt.load_scene(XML)


def test_mitsuba_xml_orients_the_spot_by_its_lookat(scene):
    spot = next(e for e in scene.emitters if e.type == "spot")
    torch.testing.assert_close(spot.params["position"], torch.tensor([-0.4, 2.4, 1.6], dtype=torch.float64))
    axis = torch.tensor([0.5, -2.2, -1.7], dtype=torch.float64)
    torch.testing.assert_close(spot.params["direction"], axis / axis.norm())
    sun = next(e for e in scene.emitters if e.type == "directional")
    torch.testing.assert_close(sun.params["direction"], torch.nn.functional.normalize(
        torch.tensor([0.6, -1.0, -0.4], dtype=torch.float64), dim=0))  # fmt: skip


@pytest.mark.parametrize("light_sampler", ["uniform", "power", "bvh"])
def test_every_light_sampler_gives_the_same_image(scene, light_sampler):
    lights = LightSet(scene, light_sampler=light_sampler)
    assert lights.count == 2 and bool((lights.powers() > 0).all())
    base = torchrt.render(scene, spp=64, integrator="direct", seed=1, light_sampler="power")
    out = torchrt.render(scene, spp=64, integrator="direct", seed=2, light_sampler=light_sampler)
    sigma = (base["variance"] + out["variance"]).mean().sqrt()
    assert float((out["color"].mean() - base["color"].mean()).abs()) < 4 * float(sigma) / math.sqrt(64 * 48) + 1e-4
