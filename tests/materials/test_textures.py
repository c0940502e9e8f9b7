"""Checkerboard textures: Mitsuba's pattern, uv of rectangles, spheres and meshes, the textured G-buffer albedo."""

from __future__ import annotations

import math

import pytest
import torch

import torchrt
from torchrt.materials.textures import eval_texture
from torchrt.scene.specs import SpecError, TextureSpec, parse_material


def _checker(**kw):
    return parse_material({"type": "diffuse", "reflectance": {"type": "checkerboard", **kw}}, "m").params["reflectance"]


def test_pattern_defaults_and_to_uv():
    tex = _checker()
    assert isinstance(tex, TextureSpec)
    uv = torch.tensor([[0.25, 0.25], [0.75, 0.75], [0.75, 0.25], [0.25, 0.75], [1.25, 0.25], [-0.25, 0.25]])
    got = eval_texture(tex, uv)[:, 0]
    torch.testing.assert_close(got, torch.tensor([0.4, 0.4, 0.2, 0.2, 0.4, 0.2]))  # -0.25 wraps to 0.75
    scaled = _checker(color0=[1, 0, 0], color1=[0, 0, 1], to_uv=[{"scale": [2, 1]}, {"offset": [0.5, 0]}])
    # u' = 2u + 0.5: u = 0.1 -> 0.7 (high), v 0.25 (low) -> colour1
    torch.testing.assert_close(eval_texture(scaled, torch.tensor([[0.1, 0.25]])), torch.tensor([[0.0, 0.0, 1.0]]))


@pytest.mark.parametrize(("bad", "message"), [
    ({"type": "wood"}, "unknown texture 'wood'; known: bitmap, checkerboard"),
    ({"type": "bitmap"}, "bitmap texture needs a filename"),
    ({"type": "checkerboard", "colour0": 1}, "unknown key"),
    ({"type": "checkerboard", "color0": 2}, "must be <= 1"),
    ({"type": "checkerboard", "to_uv": [{"rotate": 3}]}, "to_uv: expected a 3x3 matrix"),
])  # fmt: skip
def test_bad_textures_name_the_key(bad, message):
    with pytest.raises(SpecError, match=message):
        parse_material({"type": "diffuse", "reflectance": bad}, "materials.floor")


def test_uv_of_rectangles_spheres_and_plain_meshes():
    desc = {"shapes": [{"type": "rectangle"}, {"type": "sphere", "center": [0, 0, 5], "radius": 2},
                       {"type": "cube", "to_world": [{"translate": [0, 0, -5]}]}]}  # fmt: skip
    scene = torchrt.load_scene(desc)
    o = torch.tensor([[0.5, -0.5, 1.0], [0.0, 0.0, 10.0], [4.0, 0.0, 5.0], [0.3, 0.2, -2.0]])
    d = torch.tensor([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    si = scene.interaction(o, d, scene.trace(o, d), with_uv=True)
    assert si.uv is not None
    torch.testing.assert_close(si.uv[0], torch.tensor([0.75, 0.25]))  # rectangle: (local xy + 1) / 2
    torch.testing.assert_close(si.uv[1], torch.tensor([0.0, 0.0]), atol=1e-6, rtol=0)  # sphere top: theta 0
    torch.testing.assert_close(si.uv[2], torch.tensor([0.0, 0.5]), atol=1e-6, rtol=0)  # +x equator: phi 0
    assert bool(((si.uv[3] >= 0) & (si.uv[3] <= 1)).all())  # a mesh without uv: its barycentrics
    assert scene.interaction(o, d, scene.trace(o, d)).uv is None


def test_textured_albedo_and_render():
    desc = {
        "camera": {"type": "perspective", "resolution": [24, 24], "fov": 30,
                   "to_world": [{"lookat": {"origin": [0, 0, 4], "target": [0, 0, 0]}}]},
        "shapes": [{"type": "rectangle", "material": {"type": "diffuse", "reflectance": {
            "type": "checkerboard", "color0": 0.9, "color1": 0.1, "to_uv": [{"scale": 2}]}}}],
        "emitters": [{"type": "constant", "radiance": 1.0}],
    }  # fmt: skip
    out = torchrt.render(torchrt.load_scene(desc), spp=4, max_depth=2)
    albedo = out["albedo"][0, 0]
    hit = out["mesh_id"][0, 0] >= 0
    # whole pixels of each colour (edge pixels average the two, and misses count as 0)
    assert bool(((albedo[hit] - 0.9).abs() < 1e-6).any()) and bool(((albedo[hit] - 0.1).abs() < 1e-6).any())
    assert float(albedo.max()) <= 0.9 + 1e-6
    # Under a white sky a diffuse surface reflects its albedo (one bounce, max_depth 2): colour = albedo
    # in expectation, per texture colour.
    for value in (0.9, 0.1):
        inside = (albedo - value).abs() < 1e-6
        assert float(out["color"][0, 0][inside].mean()) == pytest.approx(value, rel=0.05)
    assert math.isfinite(float(out["color"].sum()))


def _bitmap_texture(tmp_path, pixels, **options):
    import numpy as np
    from PIL import Image

    path = tmp_path / "tex.png"
    Image.fromarray(np.asarray(pixels, dtype=np.uint8)).save(path)
    desc = {"shapes": [{"type": "rectangle", "material": {"type": "diffuse", "reflectance": {
        "type": "bitmap", "filename": "tex.png", **options}}}]}  # fmt: skip
    scene_file = tmp_path / "scene.json"
    import json

    scene_file.write_text(json.dumps(desc))
    return torchrt.load_scene(scene_file).materials[0].params["reflectance"]


def test_bitmap_srgb_decoding_filtering_and_wrapping(tmp_path):
    from torchrt.io.images import srgb_to_linear

    # a 2x2 image, rows top to bottom: (0, 255) / (128, 64) in every channel
    pixels = [[[0] * 3, [255] * 3], [[128] * 3, [64] * 3]]
    tex = _bitmap_texture(tmp_path, pixels)
    lin = srgb_to_linear(torch.tensor([0.0, 1.0, 128 / 255, 64 / 255]))
    # texel centres: u along columns, v down the rows from the top
    centres = torch.tensor([[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]])
    torch.testing.assert_close(eval_texture(tex, centres)[:, 0], lin)
    # bilinear: the middle of the image averages the four texels; u = 0 wraps (repeat) to the right column
    torch.testing.assert_close(eval_texture(tex, torch.tensor([[0.5, 0.5]]))[0, 0], lin.mean())
    torch.testing.assert_close(eval_texture(tex, torch.tensor([[0.0, 0.25]]))[0, 0], (lin[0] + lin[1]) / 2)
    raw = _bitmap_texture(tmp_path, pixels, raw=True, filter_type="nearest", wrap_mode="clamp")
    torch.testing.assert_close(eval_texture(raw, torch.tensor([[0.6, 0.1], [1.7, -3.0]]))[:, 0],
                               torch.tensor([1.0, 1.0]))  # fmt: skip
    mirror = _bitmap_texture(tmp_path, pixels, filter_type="nearest", wrap_mode="mirror")
    # u in [1, 1.5) mirrors back onto the right column, [1.5, 2) onto the left one
    torch.testing.assert_close(eval_texture(mirror, torch.tensor([[1.2, 0.25], [1.8, 0.25]]))[:, 0],
                               torch.tensor([1.0, 0.0]))  # fmt: skip


def test_bitmap_errors_name_the_file_and_key(tmp_path):
    desc = {"shapes": [{"type": "rectangle", "material": {"type": "diffuse", "reflectance": {
        "type": "bitmap", "filename": "missing.png"}}}]}  # fmt: skip
    with pytest.raises(torchrt.SceneError, match=r"shapes\[0\]\.material\.reflectance\.filename: .*missing\.png"):
        torchrt.load_scene(desc)
    bad = {"type": "bitmap", "filename": "x.png", "wrap_mode": "tile"}
    with pytest.raises(SpecError, match="wrap_mode: 'tile' is not one of repeat, mirror, clamp"):
        parse_material({"type": "diffuse", "reflectance": bad}, "m")
