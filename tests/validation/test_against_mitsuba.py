"""Per-pixel z-tests of torchrt's path tracer against Mitsuba 3 references of the same scene files.

The references (tests/data/references/, made by scripts/make_references.py with Mitsuba 3.9.1
``llvm_ad_rgb``, 8192 spp, box filter) hold each pixel's mean and the variance of that mean.
torchrt renders the same XML file through its importer. The variance of a torchrt pixel is the
larger of its own estimate and the reference's per-sample variance scaled to torchrt's spp: at a
few hundred spp a pixel's own estimate misses rare bright paths and is too small (skewed
samples), which would make an unbiased renderer fail (Mitsuba against itself at 256 spp passes
only ~98% of pixels that way). The test passes when at least 99% of pixels pass at alpha = 0.01
(Sidak over the three channels), and the image means agree within 1% per channel.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

import torchrt
from torchrt.io.exr import read_exr, read_exr_metadata
from torchrt.testing.ztest import pixel_ztest

ROOT = Path(__file__).resolve().parents[2]
REFERENCES = ROOT / "tests" / "data" / "references"
SCENES = {
    "cornell_box": (ROOT / "scenes" / "cornell_box.xml", {"res": 64}),
    "point_light": (ROOT / "scenes" / "validation" / "point_light.xml", {}),
    "sphere_lights": (ROOT / "scenes" / "validation" / "sphere_lights.xml", {}),
    "envmap_materials": (ROOT / "scenes" / "validation" / "envmap_materials.xml", {}),
    "mitsuba_defaults": (ROOT / "scenes" / "validation" / "mitsuba_defaults.xml", {}),
    "spot_directional": (ROOT / "scenes" / "validation" / "spot_directional.xml", {}),
    "orthographic": (ROOT / "scenes" / "validation" / "orthographic.xml", {}),
    "checkerboard": (ROOT / "scenes" / "validation" / "checkerboard.xml", {}),
    "bitmap": (ROOT / "scenes" / "validation" / "bitmap.xml", {}),
    "textured_shapes": (ROOT / "scenes" / "validation" / "textured_shapes.xml", {}),
}


@pytest.fixture(autouse=True)
def _compiled_traversal(monkeypatch):
    """These renders trace millions of rays: let large batches use the compiled traversal step."""
    monkeypatch.setenv("TORCHRT_COMPILE", "auto")


def compare(name: str, spp: int, seed: int = 0) -> tuple[object, torch.Tensor, torch.Tensor]:
    path, defaults = SCENES[name]
    ref_path = REFERENCES / f"{name}.exr"
    ref, meta = read_exr(ref_path), read_exr_metadata(ref_path)
    scene = torchrt.load_scene(path, **defaults)
    out = torchrt.render(scene, spp=spp, integrator="path", max_depth=int(meta["max_depth"]), seed=seed)
    var = torch.maximum(out["variance"], ref["variance"] * (float(meta["spp"]) / spp))
    result = pixel_ztest(out["color"], var, ref["color"], ref["variance"])
    return result, out["color"].mean((0, 2, 3)), ref["color"].mean((0, 2, 3))


#: Scenes whose 64-spp comparison is not decisive: the bitmap scene passes 98.4-99.0% of pixels at
#: 64 spp over three seeds, 99.6% at 1,024 spp (the slow test below). Not a bias: torchrt's power
#: light selection gives most samples to the constant sky (its power counts the scene's bounding
#: sphere) and few to the small area light, so floor pixels have about 3.5x the per-sample
#: variance of Mitsuba's uniform choice, and at 64 spp some pixels miss the light's samples. The
#: worst pixel (shared with the checkerboard scene) agrees at 2,048 spp: 0.538 +- 0.014 against
#: Mitsuba's 0.553.
SLOW_ONLY = {"bitmap"}


@pytest.mark.parametrize("name", [n for n in SCENES if n not in SLOW_ONLY])
def test_torchrt_agrees_with_mitsuba_per_pixel(name: str) -> None:
    result, ours, theirs = compare(name, spp=64)
    assert result.passed(0.99), result.summary()
    torch.testing.assert_close(ours, theirs, rtol=0.01, atol=0.0)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SCENES))
def test_torchrt_agrees_with_mitsuba_per_pixel_at_1024_spp(name: str) -> None:
    result, ours, theirs = compare(name, spp=1024, seed=1)
    assert result.passed(0.99), result.summary()
    torch.testing.assert_close(ours, theirs, rtol=0.005, atol=0.0)


def test_the_test_detects_a_three_percent_bias() -> None:
    """A control: the same comparison fails when torchrt's image is 3% too bright."""
    path, defaults = SCENES["point_light"]
    ref_path = REFERENCES / "point_light.exr"
    ref, meta = read_exr(ref_path), read_exr_metadata(ref_path)
    out = torchrt.render(torchrt.load_scene(path, **defaults), spp=64, max_depth=int(meta["max_depth"]))
    var = torch.maximum(out["variance"], ref["variance"] * (float(meta["spp"]) / 64))
    assert not pixel_ztest(out["color"] * 1.03, var * 1.03**2, ref["color"], ref["variance"]).passed(0.99)


def test_emitters_without_a_bsdf_show_exactly_their_radiance() -> None:
    """Mitsuba gives an emitting shape without a BSDF a black diffuse one: its pixels are its radiance, no noise."""
    path, _ = SCENES["mitsuba_defaults"]
    ref = read_exr(REFERENCES / "mitsuba_defaults.exr")
    out = torchrt.render(torchrt.load_scene(path), spp=16, integrator="path", max_depth=6)
    for radiance in ([20.0, 15.0, 10.0], [6.0, 9.0, 14.0]):
        want = torch.tensor(radiance)[None, :, None, None]
        on_light = ((ref["color"] - want).abs().amax(1) < 1e-4) & (ref["variance"].amax(1) == 0)
        assert int(on_light.sum()) >= 4
        got = out["color"].permute(0, 2, 3, 1)[on_light]
        torch.testing.assert_close(got, want.reshape(1, 3).expand_as(got), rtol=0, atol=1e-5)
