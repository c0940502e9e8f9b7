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
    assert not torch.equal(a.camera.world_from_camera, b.camera.world_from_camera)
