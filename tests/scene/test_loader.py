from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch

from torchrt import SceneError, load_scene
from torchrt.rendering import render
from torchrt.scene.transforms import parse_transform, rotation

ROOT = Path(__file__).resolve().parents[2]
CORNELL = ROOT / "scenes" / "cornell_box.json"


def _minimal(**shape):
    return {"camera": {"type": "perspective"}, "shapes": [{"type": "sphere", **shape}]}


def test_cornell_box_loads_and_faces_the_right_way():
    scene = load_scene(CORNELL, resolution=(32, 32))
    assert scene.num_triangles == 36 and len(scene.shape_names) == 8
    assert scene.camera.width == 32 and scene.render_options["spp"] == 64
    assert [m.type for m in scene.materials].count("diffuse") == 8
    light = scene.shape_names.index("light")
    assert scene.shape_emitters[light].params["radiance"].tolist() == [17.0, 12.0, 4.0]
    out = render(scene, spp=1)
    ids = out["mesh_id"][0, 0]
    # Lookat convention (Mitsuba's): the red wall is on the image's left, the green one on its right.
    assert scene.shape_names[int(ids[16, 2])] == "left wall (red)"
    assert scene.shape_names[int(ids[16, 29])] == "right wall (green)"
    assert int(ids[16, 0]) == -1  # the open front: the corner pixels see past the box
    assert scene.shape_names[int(ids[0, 16])] == "ceiling"
    assert scene.shape_names[int(ids[31, 16])] == "floor"
    assert bool(torch.isfinite(out["color"]).all())
    # The emitter shows in the emission channel.
    assert float(out["emission"][0].amax()) == 17.0


def test_json_toml_and_dict_agree(tmp_path):
    desc = _minimal(center=[0, 0, -5], radius=2.0)
    desc["render"] = {"spp": 3}
    (tmp_path / "s.json").write_text(json.dumps(desc))
    toml = '[camera]\ntype = "perspective"\n[render]\nspp = 3\n'
    toml += '[[shapes]]\ntype = "sphere"\ncenter = [0, 0, -5]\nradius = 2.0\n'
    (tmp_path / "s.toml").write_text(toml)
    scenes = [load_scene(desc), load_scene(tmp_path / "s.json"), load_scene(tmp_path / "s.toml")]
    for s in scenes:
        assert s.render_options["spp"] == 3
        torch.testing.assert_close(s.bounds()[0], torch.tensor([-2.0, -2.0, -7.0]))


def test_overrides():
    scene = load_scene(CORNELL, spp=5, resolution=(20, 10), **{"camera.fov": 30.0, "render.seed": 7})
    assert scene.render_options["spp"] == 5 and scene.render_options["seed"] == 7
    assert (scene.camera.width, scene.camera.height, scene.camera.fov) == (20, 10, 30.0)
    with pytest.raises(SceneError, match="unknown override"):
        load_scene(CORNELL, bogus=1)
    with pytest.raises(SceneError, match=r"render\.spp: expected an integer >= 1"):
        load_scene(CORNELL, spp=0)


def test_transform_order_and_forms():
    m = parse_transform([{"translate": [1, 0, 0]}, {"rotate": {"axis": [0, 0, 1], "angle": 90}}])
    # First translate, then rotate: the origin goes to (1,0,0) and then to (0,1,0).
    assert [round(v, 9) for v in (m @ torch.tensor([0, 0, 0, 1.0], dtype=torch.float64))[:3].tolist()] == [0, 1, 0]
    torch.testing.assert_close(parse_transform(m.tolist()), m)
    torch.testing.assert_close(parse_transform({"rotate": {"axis": [0, 0, 1], "angle": 90}}), rotation([0, 0, 1], 90))
    scene = load_scene(_minimal(to_world=[{"scale": 2}, {"translate": [0, 0, -5]}]))
    torch.testing.assert_close(scene.bounds()[0], torch.tensor([-2.0, -2.0, -7.0]))


def test_mesh_file_relative_to_scene(tmp_path):
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "tri.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    desc = {"camera": {"type": "perspective"}, "shapes": [{"type": "obj", "filename": "meshes/tri.obj"}]}
    (tmp_path / "s.json").write_text(json.dumps(desc))
    assert load_scene(tmp_path / "s.json").num_triangles == 1


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ('{"camera": {"type": "perspective"},}', r"bad\.json: malformed JSON at line 1"),
        (
            '{"camera": {"type": "perspective"}, "lights": []}',
            r"bad\.json: lights: unknown key; allowed: animation, camera, emitters",
        ),
        ('{"camera": {"fov": 40}}', r"camera\.type: missing required key"),
        ('{"camera": {"type": "fisheye"}}', r"camera\.type: unknown camera 'fisheye'; known: perspective, thinlens"),
        ('{"shapes": [{"type": "torus"}]}', r"shapes\[0\]\.type: unknown shape 'torus'; known: obj, ply"),
        (
            '{"shapes": [{"type": "sphere", "material": {"type": "velvet"}}]}',
            r"shapes\[0\]\.material\.type: unknown material 'velvet'; known: diffuse",
        ),
        (
            '{"shapes": [{"type": "sphere", "material": "gold"}]}',
            r"shapes\[0\]\.material: unknown material name 'gold'",
        ),
        ('{"shapes": [{"type": "sphere", "colour": 1}]}', r"shapes\[0\]\.colour: unknown key"),
        (
            '{"shapes": [{"type": "obj", "filename": "nope.obj"}]}',
            r"shapes\[0\]\.filename: mesh file not found: .*nope\.obj",
        ),
        (
            '{"shapes": [{"type": "sphere", "to_world": [{"translate": [NaN, 0, 0]}]}]}',
            r"shapes\[0\]\.to_world\[0\]\.translate: non-finite",
        ),
        (
            '{"shapes": [{"type": "sphere", "to_world": [{"scale": [1, 2, 1]}]}]}',
            r"shapes\[0\]\.to_world: a sphere's transform may only",
        ),
        (
            '{"shapes": [{"type": "sphere", "to_world": [{"shear": 1}]}]}',
            r"unknown operation 'shear'; known: lookat, matrix",
        ),
        (
            '{"shapes": [{"type": "sphere", "emitter": {"type": "point", "position": [0, 0, 0]}}]}',
            r"shapes\[0\]\.emitter\.type: 'point' is not allowed here; allowed: area",
        ),
        ('{"materials": {"m": {"type": "diffuse", "reflectance": 1.5}}}', r"materials\.m\.reflectance: must be <= 1"),
        ('{"materials": {"m": {"type": "conductor", "material": "Unobtainium"}}}', r"unknown metal 'Unobtainium'"),
        ('{"materials": {"m": {"type": "dielectric", "int_ior": "jelly"}}}', r"unknown IOR name 'jelly'"),
        (
            '{"emitters": [{"type": "envmap", "filename": "sky.exr"}]}',
            r"emitters\[0\]\.filename: environment map not found",
        ),
        ('{"render": {"integrator": "photon"}}', r"render\.integrator: unknown integrator 'photon'; known: path"),
        ('{"render": {"sampler": "magic"}}', r"render\.sampler: unknown sampler 'magic'"),
        (
            '{"camera": {"type": "perspective", "resolution": [0, 10]}}',
            r"camera\.resolution\[0\]: expected an integer in \[1, 65536\], got 0",
        ),
        (
            '{"camera": {"type": "perspective", "resolution": [16, 100000000000000000000]}}',
            r"camera\.resolution\[1\]: expected an integer in \[1, 65536\]",
        ),
    ],
)
def test_errors_name_file_and_key(tmp_path, text, pattern):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(SceneError, match=pattern):
        load_scene(path)


def test_file_level_errors(tmp_path):
    with pytest.raises(SceneError, match=r"missing\.json: scene file not found"):
        load_scene(tmp_path / "missing.json")
    (tmp_path / "s.yaml").write_text("a: 1")
    with pytest.raises(SceneError, match=r"unknown scene file type '\.yaml'"):
        load_scene(tmp_path / "s.yaml")
    (tmp_path / "bad.toml").write_text("[camera\n")
    with pytest.raises(SceneError, match=r"bad\.toml: malformed TOML"):
        load_scene(tmp_path / "bad.toml")
    (tmp_path / "empty.obj").write_text("v 0 0 0\nv 1 0 0\n")
    (tmp_path / "e.json").write_text('{"shapes": [{"type": "obj", "filename": "empty.obj"}]}')
    with pytest.raises(SceneError, match=r"shapes\[0\]\.filename: .*empty\.obj holds no triangles"):
        load_scene(tmp_path / "e.json")


def test_materials_resolved_with_defaults():
    scene = load_scene(
        {
            "materials": {"gold": {"type": "roughconductor", "material": "Au"}},
            "shapes": [
                {"type": "sphere", "material": "gold"},
                {"type": "cube", "material": {"type": "twosided", "bsdf": {"type": "roughplastic"}}},
                {"type": "disk", "material": {"type": "dielectric", "int_ior": "water"}},
                {"type": "rectangle"},
            ],
        }
    )
    gold, plastic, water, default = scene.materials
    assert gold.params["alpha"] == 0.1 and gold.params["distribution"] == "ggx"
    assert gold.albedo[0] > gold.albedo[2]  # gold reflects red more than blue
    assert plastic.type == "twosided" and plastic.params["bsdf"].type == "roughplastic"
    assert water.params["int_ior"] == pytest.approx(1.333) and water.params["ext_ior"] == pytest.approx(1.000277)
    assert default.type == "diffuse" and default.albedo.tolist() == [0.5, 0.5, 0.5]
    assert scene.num_triangles == 12 + 64 + 2
    assert not math.isnan(float(scene.bounds()[1].sum()))


def test_mitsuba_xml_cornell_equals_native():
    native = load_scene(CORNELL).build()
    xml = load_scene(ROOT / "scenes" / "cornell_box.xml").build()
    assert xml.shape_names == native.shape_names
    torch.testing.assert_close(xml._tri, native._tri, atol=1e-6, rtol=0)
    torch.testing.assert_close(xml.camera.world_from_camera, native.camera.world_from_camera)
    assert (xml.camera.width, xml.camera.height, xml.camera.fov) == (256, 256, native.camera.fov)
    assert xml.render_options == native.render_options
    for a, b in zip(xml.materials, native.materials, strict=True):
        assert a.type == b.type
        torch.testing.assert_close(a.albedo, b.albedo)
    light = native.shape_names.index("light")
    torch.testing.assert_close(
        xml.shape_emitters[light].params["radiance"], native.shape_emitters[light].params["radiance"]
    )
    # $defaults are overridable through load_scene, like mitsuba.load_file(path, spp=...).
    assert load_scene(ROOT / "scenes" / "cornell_box.xml", res="32").camera.width == 32


def test_mitsuba_errors_become_scene_errors(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text('<scene version="3.0.0">\n  <medium type="homogeneous"/>\n</scene>\n')
    with pytest.raises(SceneError, match=r"bad\.xml, line 2: <medium"):
        load_scene(bad)


def _animated(frames=5):
    return {
        "camera": {"type": "perspective", "resolution": [16, 16]},
        "shapes": [{"name": "ball", "type": "sphere", "radius": 0.5}, {"name": "floor", "type": "rectangle"}],
        "animation": {
            "frames": frames,
            "camera": [
                {"frame": 0, "to_world": [{"lookat": {"origin": [0, 0, -5], "target": [0, 0, 0]}}]},
                {"frame": frames - 1, "to_world": [{"lookat": {"origin": [5, 0, 0], "target": [0, 0, 0]}}]},
            ],
            "shapes": {"ball": [{"frame": 0, "to_world": [{"translate": [0, 0, 0]}]},
                                {"frame": frames - 1, "to_world": [{"translate": [4, 0, 0]}]}]},
        },
    }  # fmt: skip


def test_animation_keys_interpolate_and_keep_previous_frame():
    first = load_scene(_animated(), frame=0)
    mid = load_scene(_animated(), frame=2)
    last = load_scene(_animated(), frame=4)
    assert mid.frames == 5 and mid.frame == 2
    # The ball moves linearly: centre x = 0, 2, 4; its radius stays.
    for scene, x in ((first, 0.0), (mid, 2.0), (last, 4.0)):
        lo, hi = scene.build()._sph_c[0], scene._sph_r[0]
        assert float(lo[0]) == pytest.approx(x) and float(hi) == pytest.approx(0.5)
    # prev_from_current maps the ball back by one frame (1 unit); the static floor stays put.
    p = torch.tensor([2.0, 0, 0, 1], dtype=torch.float64)
    assert (mid.prev_from_current[0] @ p)[:3].tolist() == pytest.approx([1.0, 0.0, 0.0])
    assert torch.equal(mid.prev_from_current[1], torch.eye(4, dtype=torch.float64))
    # Position moves along the chord (lerp); the viewing direction turns by slerp, 45 degrees at the midpoint.
    m = mid.camera.world_from_camera
    assert m[:3, 3].tolist() == pytest.approx([2.5, 0.0, -2.5])
    assert m[:3, 2].tolist() == pytest.approx([-math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)])
    torch.testing.assert_close(
        mid.camera.prev_world_from_camera, load_scene(_animated(), frame=1).camera.world_from_camera
    )
    torch.testing.assert_close(first.camera.prev_world_from_camera, first.camera.world_from_camera)


def test_animation_errors():
    with pytest.raises(SceneError, match=r"frame: must be an integer in \[0, 5\), got 5"):
        load_scene(_animated(), frame=5)
    bad = _animated()
    bad["animation"]["shapes"]["moon"] = bad["animation"]["shapes"].pop("ball")
    with pytest.raises(SceneError, match=r"animation\.shapes\.moon: no shape has this name"):
        load_scene(bad)
    bad = _animated()
    bad["animation"]["camera"][1]["frame"] = 9
    with pytest.raises(SceneError, match=r"animation\.camera\[1\]\.frame: must be < animation\.frames \(5\)"):
        load_scene(bad)
    bad = _animated()
    bad["animation"]["camera"].reverse()
    with pytest.raises(SceneError, match="key frames must increase strictly"):
        load_scene(bad)


@pytest.mark.parametrize("ext", ["ply", "stl", "glb", "off"])
def test_mesh_formats_through_trimesh(tmp_path, ext):
    import trimesh

    box = trimesh.creation.box(extents=(1, 2, 3))
    box.export(tmp_path / f"box.{ext}")
    scene = load_scene(
        {"shapes": [{"type": ext if ext != "off" else "mesh", "filename": str(tmp_path / f"box.{ext}")}]}
    )
    assert scene.num_triangles == 12
    torch.testing.assert_close(scene.bounds()[1], torch.tensor([0.5, 1.0, 1.5]))


def test_device_reaches_scene_files_and_builtins():
    from torchrt.scene.builtin import load_builtin
    from torchrt.scene.loader import load_scene

    root = Path(__file__).resolve().parents[2]
    for scene in (load_scene(root / "scenes" / "cornell_box.xml", device="cpu"),
                  load_builtin("two_sphere_lights", device=torch.device("cpu"))):  # fmt: skip
        assert scene.device == torch.device("cpu")
    with pytest.raises(SceneError, match=r"cornell_box\.json: device 'nonsense' is not usable here"):
        load_scene(root / "scenes" / "cornell_box.json", device="nonsense")
    if not torch.cuda.is_available():
        with pytest.raises(SceneError, match="device 'cuda' is not usable here"):
            load_builtin("cornell_box", device="cuda")


@pytest.mark.parametrize(
    ("shape", "pattern"),
    [
        ({"type": []}, r"shapes\[0\]\.type: unknown shape \[\]"),  # was TypeError: unhashable type: 'list'
        ({"type": "sphere", "name": []}, r"shapes\[0\]\.name: expected a string, got \[\]"),  # was TypeError
        ({"type": "sphere", "center": [1e30, 0, 0]}, r"shapes\[0\]: world-space coordinates reach 1e\+30"),
        ({"type": "rectangle", "to_world": [{"translate": [0, 1e300, 0]}]}, r"shapes\[0\]: world-space coordinates"),
    ],
)
def test_bad_shapes_found_by_fuzzing_name_the_key(shape, pattern):
    """Found by tests/scene/test_bad_input.py: a sphere at 1e30 used to reach the renderer as infinite light power."""
    with pytest.raises(SceneError, match=pattern):
        load_scene({"shapes": [shape]})
