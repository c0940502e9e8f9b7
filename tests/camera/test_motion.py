"""Motion vectors: analytic camera motion, object motion, and agreement with the previous frame's render."""

import math

import pytest
import torch

import torchrt
from torchrt.camera import PerspectiveCamera
from torchrt.camera.motion import motion_vectors


def _plane_positions(cam: PerspectiveCamera, z_plane: float) -> torch.Tensor:
    """World positions where the pixel-centre rays of ``cam`` meet the plane z = z_plane."""
    pix = torch.arange(cam.num_pixels)
    o, d = cam.generate_rays(pix, torch.full((cam.num_pixels, 2), 0.5))
    t = (z_plane - o[:, 2]) / d[:, 2]
    p = o + t[:, None] * d
    return p.reshape(cam.height, cam.width, 3).permute(2, 0, 1)[None]


def test_camera_translation_moves_a_plane_by_focal_times_shift_over_depth() -> None:
    cam = PerspectiveCamera.from_look_at([0, 0, 5], [0, 0, 0], [0, 1, 0], 40.0, 32, 24)
    prev = PerspectiveCamera.from_look_at([0.1, 0, 5], [0.1, 0, 0], [0, 1, 0], 40.0, 32, 24)
    cam.prev_world_from_camera = prev.world_from_camera
    pos = _plane_positions(cam, 0.0)
    motion = motion_vectors(cam, pos, torch.zeros(1, 1, 24, 32))
    focal = 32 / (2 * math.tan(math.radians(40.0) / 2))  # pixels per unit at depth 1 (fov along x)
    expected = -focal * 0.1 / 5.0
    # Seen from the previous camera, 0.1 to the right, the plane appeared further left: prev_x < x.
    torch.testing.assert_close(motion[0, 0], torch.full((24, 32), expected), atol=1e-3, rtol=1e-4)
    torch.testing.assert_close(motion[0, 1], torch.zeros(24, 32), atol=1e-3, rtol=0)


def test_camera_rotation_moves_the_background_and_objects_add_their_motion() -> None:
    cam = PerspectiveCamera.from_look_at([0, 0, 5], [0, 0, 0], [0, 1, 0], 40.0, 16, 16)
    same = motion_vectors(cam, torch.zeros(1, 3, 16, 16), torch.full((1, 1, 16, 16), -1.0))
    assert float(same.abs().max()) < 1e-4  # background, static camera
    prev = PerspectiveCamera.from_look_at([0, 0, 5], [0, 0.2, 0], [0, 1, 0], 40.0, 16, 16)
    cam.prev_world_from_camera = prev.world_from_camera
    bg = motion_vectors(cam, torch.zeros(1, 3, 16, 16), torch.full((1, 1, 16, 16), -1.0))
    assert float(bg[0, 1].mean()) > 0.5 and bool(torch.isfinite(bg).all())  # the camera tilted up
    still = PerspectiveCamera.from_look_at([0, 0, 5], [0, 0, 0], [0, 1, 0], 40.0, 16, 16)
    moved = torch.eye(4, dtype=torch.float64)
    moved[1, 3] = -0.1  # the object was 0.1 lower in the previous frame
    pos = _plane_positions(still, 0.0)
    m = motion_vectors(still, pos, torch.zeros(1, 1, 16, 16), [moved])
    focal = 16 / (2 * math.tan(math.radians(40.0) / 2))
    torch.testing.assert_close(m[0, 1], torch.full((16, 16), focal * 0.1 / 5.0), atol=1e-3, rtol=1e-4)


def test_bad_shapes_and_missing_transforms_are_named() -> None:
    cam = PerspectiveCamera.from_look_at([0, 0, 5], [0, 0, 0], [0, 1, 0], 40.0, 4, 4)
    with pytest.raises(ValueError, match="position must be"):
        motion_vectors(cam, torch.zeros(1, 3, 4, 5), torch.zeros(1, 1, 4, 4))
    with pytest.raises(ValueError, match="mesh id 2"):
        motion_vectors(cam, torch.zeros(1, 3, 4, 4), torch.full((1, 1, 4, 4), 2.0), [torch.eye(4)])


def test_motion_agrees_with_the_previous_frames_render() -> None:
    """prev_xy = xy + motion sees, in frame f-1's render, the point this frame's pixel saw (moved by its shape)."""
    import json

    desc = json.loads(open("scenes/animated_room.json").read())
    for shape in desc["shapes"]:  # mesh paths relative to the scene folder
        if "filename" in shape:
            shape["filename"] = "scenes/" + shape["filename"]
    cam, ball = desc["animation"]["camera"], desc["animation"]["shapes"]["moving ball"]
    # Two frames far apart: the camera and the ball move by several pixels.
    desc["animation"] = {"frames": 2, "camera": [dict(cam[0], frame=0), dict(cam[1], frame=1)],
                         "shapes": {"moving ball": [dict(ball[0], frame=0), dict(ball[1], frame=1)]}}  # fmt: skip
    res = [64, 48]
    now = torchrt.load_scene(desc, frame=1, resolution=res)
    before = torchrt.load_scene(desc, frame=0, resolution=res)
    a = torchrt.render(now, spp=1, integrator="eyelight", seed=1)
    b = torchrt.render(before, spp=1, integrator="eyelight", seed=2)
    assert float(a["motion"].abs().amax((2, 3)).min()) > 5.0  # the camera moves by several pixels
    h, w = res[1], res[0]
    jj, ii = torch.meshgrid(torch.arange(w) + 0.5, torch.arange(h) + 0.5, indexing="xy")

    def share_within(motion: torch.Tensor, pixels: float) -> tuple[float, float]:
        px = (jj + motion[0, 0]).floor().long()
        py = (ii + motion[0, 1]).floor().long()
        ids = a["mesh_id"][0, 0].long()
        inside = (px >= 0) & (px < w) & (py >= 0) & (py < h) & (ids >= 0)
        pxc, pyc = px.clamp(0, w - 1), py.clamp(0, h - 1)
        seen = b["position"][0][:, pyc, pxc]  # (3,H,W): what frame 11 saw where the motion points
        p = a["position"][0]
        transforms = torch.stack([t.float() for t in now.prev_from_current])[ids.clamp(min=0)]  # (H,W,4,4)
        p_prev = (transforms[..., :3, :3] @ p.permute(1, 2, 0)[..., None])[..., 0] + transforms[..., :3, 3]
        ok = inside & (b["mesh_id"][0, 0].long()[pyc, pxc] == ids)
        err = (seen.permute(1, 2, 0) - p_prev).norm(dim=-1)[ok]
        view = torch.nn.functional.normalize(p - now.camera.world_from_camera[:3, 3].float()[:, None, None], dim=0)
        cos = (view * a["normal"][0]).sum(0).abs().clamp(min=0.2)  # a pixel's footprint grows at grazing angles
        footprint = (a["depth"][0, 0] * 2 * math.tan(math.radians(55) / 2) / w / cos)[ok]
        return float(ok.float().mean()), float((err < pixels * footprint).float().mean())

    found, close = share_within(a["motion"], 2.0)
    assert found > 0.7 and close > 0.9
    _, control = share_within(torch.zeros_like(a["motion"]), 2.0)  # no motion: the test can fail
    assert control < close - 0.3
