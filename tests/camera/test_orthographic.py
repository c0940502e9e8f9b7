"""The orthographic camera: parallel rays over Mitsuba's sensor rectangle, projection and motion vectors."""

from __future__ import annotations

import pytest
import torch

import torchrt
from torchrt.camera import OrthographicCamera
from torchrt.camera.motion import motion_vectors


def test_rays_are_parallel_and_cover_the_sensor():
    cam = OrthographicCamera.from_look_at([0, 0, -5], [0, 0, 0], [0, 1, 0], 40, 20, scale=2.0)
    g = torch.Generator().manual_seed(0)
    pix = torch.randint(0, cam.num_pixels, (5000,), generator=g)
    u = torch.rand(5000, 2, generator=g)
    o, d = cam.generate_rays(pix, u)
    assert torch.equal(d, torch.tensor([[0.0, 0.0, 1.0]]).expand_as(d))
    # x spans [-2, 2] (scale 2), y [-1, 1] (aspect 2); the sensor plane sits at z = -5 + near_clip.
    assert float(o[:, 0].abs().max()) <= 2.0 and float(o[:, 0].abs().max()) > 1.95
    assert float(o[:, 1].abs().max()) <= 1.0 and float(o[:, 1].abs().max()) > 0.95
    torch.testing.assert_close(o[:, 2], torch.full_like(o[:, 2], -4.99))
    # raster +x is camera -x (image left = camera +x), row 0 is the top
    corner = cam.generate_rays(torch.tensor([0]), torch.zeros(1, 2))[0][0]
    assert float(corner[0]) == pytest.approx(2.0) and float(corner[1]) == pytest.approx(1.0)


def test_project_inverts_generate_rays_and_ignores_depth():
    cam = OrthographicCamera.from_look_at([1, 2, 3], [0, 0, 0], [0, 1, 0], 16, 12, scale=1.5)
    pix = torch.arange(cam.num_pixels)
    u = torch.full((cam.num_pixels, 2), 0.25)
    o, d = cam.generate_rays(pix, u)
    for t in (0.0, 3.0):
        xy, _ = cam.project((o + t * d).double())
        want = torch.stack([(pix % 16).double() + 0.25, (pix // 16).double() + 0.25], 1)
        torch.testing.assert_close(xy, want, atol=1e-4, rtol=0)


def test_motion_vectors_of_a_sliding_camera():
    cam = OrthographicCamera.from_look_at([0, 0, -5], [0, 0, 0], [0, 1, 0], 8, 8)
    prev = cam.world_from_camera.clone()
    prev[0, 3] += 0.25  # the previous camera sat 0.25 to world +x: image left is camera +x
    cam.prev_world_from_camera = prev
    pos = torch.zeros(1, 3, 8, 8)
    mv_hit = motion_vectors(cam, pos, torch.zeros(1, 1, 8, 8))
    mv_bg = motion_vectors(cam, pos, torch.full((1, 1, 8, 8), -1.0))
    # 0.25 world units is 1 pixel (the sensor is 2 units over 8 pixels); surface and background agree
    torch.testing.assert_close(mv_hit[0, 0], torch.ones(8, 8))
    torch.testing.assert_close(mv_bg, mv_hit)
    assert float(mv_hit[0, 1].abs().max()) < 1e-6


def test_native_format_and_errors():
    desc = {"camera": {"type": "orthographic", "resolution": [8, 6], "near_clip": 0.5,
                       "to_world": [{"scale": [2, 2, 1]}, {"lookat": {"origin": [0, 0, 5], "target": [0, 0, 0]}}]},
            "shapes": [{"type": "sphere"}]}  # fmt: skip
    scene = torchrt.load_scene(desc)
    assert isinstance(scene.camera, OrthographicCamera) and scene.camera.near_clip == 0.5
    out = torchrt.render(scene, spp=1, integrator="eyelight")
    assert float((out["mesh_id"] >= 0).float().mean()) > 0.2
    bad = {**desc, "camera": {**desc["camera"], "fov": 30}}
    with pytest.raises(torchrt.SceneError, match=r"camera\.fov: unknown key"):
        torchrt.load_scene(bad)
