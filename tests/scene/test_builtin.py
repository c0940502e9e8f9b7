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
    with pytest.raises(SceneError, match="not a built-in scene; built-in: animated_room, ao_bunny"):
        load_builtin("nope")
