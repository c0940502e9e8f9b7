from __future__ import annotations

import pytest
import torch

from torchrt import Scene
from torchrt.camera import PerspectiveCamera
from torchrt.rendering import render
from torchrt.scene.builtin import load_builtin


def _plane_scene(closed: bool):
    scene = Scene()
    if closed:
        # The inside of a closed box, seen from its centre: every AO ray is blocked.
        import trimesh

        scene.add_trimesh(trimesh.creation.box(extents=(2, 2, 2)), smooth=False)
        cam = [0.0, 0.0, 0.0]
    else:
        scene.add_mesh(torch.tensor([[-50.0, 0, -50], [50, 0, -50], [50, 0, 50], [-50, 0, 50]]), [[0, 1, 2], [0, 2, 3]])
        cam = [0.0, 1.0, 2.0]
    scene.camera = PerspectiveCamera.from_look_at(cam, [0, -1, -1] if not closed else [0, 0, -1], [0, 1, 0], fov=40,
                                                  width=8, height=8)  # fmt: skip
    return scene


@pytest.mark.parametrize("ao_sampling", ["cosine", "uniform"])
def test_open_plane_is_unoccluded(ao_sampling):
    out = render(_plane_scene(False), spp=64, integrator="ao", ao_sampling=ao_sampling)
    ao = out["color"][0, 0]
    if ao_sampling == "cosine":
        assert bool((ao == 1.0).all())  # every cosine sample of an open hemisphere weighs exactly 1
    else:
        # 2 cos(theta) has mean 1 and variance 1/3: 64 spp x 64 pixels.
        assert float(ao.mean()) == pytest.approx(1.0, abs=4 * (1 / 3 / (64 * 64)) ** 0.5)


@pytest.mark.parametrize("ao_sampling", ["cosine", "uniform"])
def test_closed_box_is_occluded_unless_short_range(ao_sampling):
    scene = _plane_scene(True)
    assert float(render(scene, spp=8, integrator="ao", ao_sampling=ao_sampling)["color"].max()) == 0.0
    short = render(scene, spp=8, integrator="ao", ao_sampling="cosine", max_distance=1e-3)["color"]
    assert bool((short == 1.0).all())


def test_cosine_beats_uniform_variance_on_ao_bunny():
    # Lesson L1's direction: per-pixel variance over 8 independent 1-spp renders.
    scene = load_builtin("ao_bunny", resolution=(24, 24))
    runs = {k: torch.stack([render(scene, spp=1, seed=s, integrator="ao", ao_sampling=k)["color"][0, 0]
                            for s in range(8)]) for k in ("cosine", "uniform")}  # fmt: skip
    var = {k: float(v.var(0).mean()) for k, v in runs.items()}
    assert var["uniform"] > 1.2 * var["cosine"], var
    assert abs(float(runs["uniform"].mean()) - float(runs["cosine"].mean())) < 0.05  # same expectation


def test_ao_options_errors():
    scene = _plane_scene(False)
    with pytest.raises(ValueError, match="available: cosine, uniform"):
        render(scene, integrator="ao", ao_sampling="stratified")
    with pytest.raises(ValueError, match="max_distance must be > 0"):
        render(scene, integrator="ao", max_distance=0.0)
    with pytest.raises(ValueError, match="integrator 'eyelight' has no option 'max_distance'; its options: none"):
        render(scene, integrator="eyelight", max_distance=1.0)


def test_sobol_ao_error_below_independent():
    # L5's direction on the AO scene: at 16 spp, Sobol's squared error against a 256-spp
    # reference is below independent sampling's (same ray budget).
    scene = load_builtin("ao_bunny", resolution=(20, 20))
    ref = render(scene, spp=256, integrator="ao", sampler="sobol", seed=99)["color"]
    err = {k: float(((render(scene, spp=16, integrator="ao", sampler=k, seed=1)["color"] - ref) ** 2).mean())
           for k in ("independent", "sobol")}  # fmt: skip
    assert err["sobol"] < err["independent"], err
