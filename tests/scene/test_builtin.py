from __future__ import annotations

import pytest
import torch

from torchrt import SceneError
from torchrt.rendering import render
from torchrt.scene.builtin import builtin_names, load_builtin


@pytest.mark.parametrize("name", builtin_names())
def test_every_builtin_scene_loads_and_renders_without_nan(name):
    overrides = {"count": 20} if name == "many_lights" else {}
    scene = load_builtin(name, resolution=(16, 12), **overrides)
    out = render(scene, spp=1)
    assert out["color"].shape == (1, 3, 12, 16)
    assert bool(torch.isfinite(out["color"]).all())
    assert float((out["mesh_id"] >= 0).float().mean()) > 0.3, "the camera should see the scene"


def test_builtin_set_and_errors():
    assert {"cornell_box", "ao_bunny", "two_sphere_lights", "bunny_skinny_light", "box_light_center",
            "box_light_corner", "mirror_sphere", "many_lights"} <= set(builtin_names())  # fmt: skip
    scene = load_builtin("many_lights", count=100)
    assert scene.num_spheres == 100 and sum(e is not None for e in scene.shape_emitters) == 100
    again = load_builtin("many_lights", count=100)
    torch.testing.assert_close(scene.bounds()[0], again.bounds()[0])  # deterministic
    with pytest.raises(SceneError, match=r"count must be in 1\.\.100000"):
        load_builtin("many_lights", count=0)
    with pytest.raises(SceneError, match="not a built-in scene; built-in: animated_room, animated_textured, ao_bunny"):
        load_builtin("nope")


def test_animated_textured_scene_has_varying_albedo_and_motion():
    import torchrt

    a = load_builtin("animated_textured", frame=3, resolution=(40, 30))
    b = load_builtin("animated_textured", frame=4, resolution=(40, 30))
    assert a.frames == 32
    out = torchrt.render(a, spp=2, max_depth=3)
    floor = out["mesh_id"][0, 0] == 0
    values = out["albedo"][0, 0][floor]
    assert float(values.max() - values.min()) > 0.4  # the checkerboard, not one colour
    assert float(out["motion"].abs().max()) > 0.1  # the camera moves between frames
    # the camera's origin moves linearly between the keys at frames 0 and 16 (docs/animation.md)
    key0, key16 = torch.tensor([-1.8, 1.4, 3.5]), torch.tensor([0.0, 1.5, 3.0])
    for scene, f in ((a, 3), (b, 4)):
        origin = scene.camera.world_from_camera[:3, 3].float()
        torch.testing.assert_close(origin, key0 + f / 16 * (key16 - key0), rtol=0, atol=1e-6)


def test_scenes_dir_prefers_the_packaged_copy_and_falls_back_to_the_source_tree(tmp_path):
    from torchrt.scene.data import SOURCE_SCENES, scenes_dir

    packaged, source = tmp_path / "torchrt" / "_scenes", tmp_path / "scenes"
    source.mkdir()
    assert scenes_dir(packaged, source) == source
    packaged.mkdir(parents=True)
    assert scenes_dir(packaged, source) == packaged
    assert scenes_dir(tmp_path / "a", tmp_path / "b") == tmp_path / "a"  # neither: name where an install puts them
    assert (SOURCE_SCENES / "cornell_box.json").is_file()


def test_a_built_package_carries_the_scenes_and_finds_them_without_the_source_tree(tmp_path):
    """What a non-editable ``pip install .`` gets: setup.py's build_py copies scenes/ to torchrt/_scenes."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    build = tmp_path / "build"
    build.mkdir()
    cmd = [sys.executable, "setup.py", "-q", "egg_info", "--egg-base", str(build),
           "build_py", "--build-lib", str(build)]  # fmt: skip
    done = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert (build / "torchrt" / "_scenes" / "cornell_box.json").is_file()
    assert (build / "torchrt" / "_scenes" / "meshes" / "bunny.obj").is_file()
    probe = ("import torchrt.scene.builtin as b, torchrt.scene.demo as d; "
             "s = b.load_builtin('glossy_envmap', resolution=(8, 6)); "
             "print(b.SCENES_DIR); print(d.BUNNY_PATH.is_file()); print(','.join(b.builtin_names())); "
             "print(s.num_triangles)")  # fmt: skip
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"PYTHONPATH": str(build)}
    done = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=120, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    where, bunny, names, triangles = done.stdout.split()
    assert Path(where) == build / "torchrt" / "_scenes"
    assert bunny == "True" and "cornell_box" in names.split(",") and int(triangles) > 27_000
