"""The native camera rays (camera/csrc/camera.h) agree with the tensor cameras' generate_rays."""

from __future__ import annotations

import pytest
import torch

from torchrt import native
from torchrt.camera import OrthographicCamera, PerspectiveCamera
from torchrt.camera.native import camera_rays, pack_camera
from torchrt.sampling.samplers import SAMPLER_TYPES, Sampler

pytestmark = pytest.mark.skipif(not native.available(), reason="no C++ compiler: the tensor path is all there is")

#: float32 rays from double arithmetic: the two sides round the same double results (up to the
#: order of a 3x3 product's terms), so they differ by at most one float32 ulp of the larger component.
ULP = 2.0**-23


def _cameras(width: int, height: int) -> dict[str, object]:
    look = ([0.3, 1.1, -4.0], [0.1, 0.4, 0.2], [0.0, 1.0, 0.1])
    size = {"width": width, "height": height}
    return {
        "pinhole": PerspectiveCamera.from_look_at(*look, fov=47, **size),
        "pinhole fov y": PerspectiveCamera.from_look_at(*look, fov=30, fov_axis="y", **size),
        "thin lens": PerspectiveCamera.from_look_at(*look, fov=40, lens_radius=0.2, focus_distance=3.5, **size),
        "orthographic": OrthographicCamera.from_look_at(*look, scale=1.7, **size),
    }


def _tensor_rays(cam, sampler, pixel, index):
    return cam.generate_rays(pixel, sampler.get_2d(pixel, index, 0), sampler.get_2d(pixel, index, 2))


@pytest.mark.parametrize("sampler_name", SAMPLER_TYPES)
@pytest.mark.parametrize("camera_name", ["pinhole", "pinhole fov y", "thin lens", "orthographic"])
def test_native_rays_agree_with_the_tensor_camera(camera_name, sampler_name):
    width, height = 41, 29
    cam = _cameras(width, height)[camera_name]
    sampler = Sampler(sampler_name, spp=16, seed=12345, width=width, height=height)
    gen = torch.Generator().manual_seed(len(camera_name) * 31 + len(sampler_name))
    n = 4000
    pixel = torch.randint(0, width * height, (n,), generator=gen)
    index = torch.randint(0, 16, (n,), generator=gen)
    got = camera_rays(cam, sampler, pixel, index)
    assert got is not None
    want = _tensor_rays(cam, sampler, pixel, index)
    for g, w, what in ((got[0], want[0], "origin"), (got[1], want[1], "direction")):
        assert g.dtype == torch.float32 and g.shape == (n, 3)
        scale = w.abs().amax(1, keepdim=True).clamp(min=1e-30)
        err = ((g - w).abs() / scale).max().item()
        assert err <= ULP, f"{camera_name}, {sampler_name}: {what} differs by {err / ULP:.2f} ulp"
        assert (g == w).float().mean() > 0.9  # almost every component is the same float
    assert torch.allclose(got[1].norm(dim=1), torch.ones(n), atol=1e-6)


def test_lens_samples_move_the_origin_only_for_a_thin_lens():
    cam = _cameras(8, 6)
    sampler = Sampler("independent", spp=4, seed=3, width=8, height=6)
    pixel, index = torch.arange(48), torch.zeros(48, dtype=torch.int64)
    pin = camera_rays(cam["pinhole"], sampler, pixel, index)
    lens = camera_rays(cam["thin lens"], sampler, pixel, index)
    eye = cam["pinhole"].world_from_camera[:3, 3].float()
    assert torch.allclose(pin[0], eye.expand(48, 3))
    offsets = (lens[0] - eye).norm(dim=1)
    assert bool((offsets > 0).all()) and float(offsets.max()) <= 0.2 * (1 + 1e-5)


def test_unsupported_cameras_and_devices_take_the_tensor_code():
    sampler = Sampler("independent", spp=1, width=4, height=4)
    assert pack_camera(object()) is None
    assert camera_rays(object(), sampler, torch.arange(4), torch.zeros(4, dtype=torch.int64)) is None
    cam = _cameras(4, 4)["pinhole"]
    with pytest.raises(ValueError, match="pixel and index"):
        camera_rays(cam, sampler, torch.arange(4), torch.zeros(3, dtype=torch.int64))
    empty = camera_rays(cam, sampler, torch.zeros(0, dtype=torch.int64), torch.zeros(0, dtype=torch.int64))
    assert empty is not None and empty[0].shape == (0, 3)
