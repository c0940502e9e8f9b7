"""Camera rays in the native library: ``generate_rays`` with the sampler's dimensions 0-3, one call.

The native path tracer's renders start here (:class:`~torchrt.rendering.shading.Shader` with
``shading`` fused or staged): the film jitter (dimensions 0, 1) and the lens sample (2, 3) are
drawn by the native samplers (the same bits as :meth:`Sampler.get_2d`), and the ray is the tensor
camera's arithmetic in the same order in double precision (``csrc/camera.h``), so the float32 rays
agree with :meth:`PerspectiveCamera.generate_rays` and :meth:`OrthographicCamera.generate_rays` to
within one rounding of their double results (``tests/camera/test_native_camera.py``).
"""

from __future__ import annotations

import ctypes
from typing import Any

import torch

from torchrt.camera.orthographic import OrthographicCamera
from torchrt.camera.perspective import PerspectiveCamera
from torchrt.native import call, function
from torchrt.sampling.native import sampler_record, sampler_tensor
from torchrt.sampling.samplers import Sampler

__all__ = ["TrtCamera", "camera_rays", "pack_camera"]

_D2 = ctypes.c_double * 2


class TrtCamera(ctypes.Structure):
    """``TrtCamera`` of ``csrc/camera.h``."""

    _fields_ = [
        ("kind", ctypes.c_int32), ("width", ctypes.c_int64), ("raster_scale", _D2), ("raster_offset", _D2),
        ("world", ctypes.c_double * 12), ("lens_radius", ctypes.c_double), ("focus_distance", ctypes.c_double),
        ("near_clip", ctypes.c_double),
    ]  # fmt: skip


def pack_camera(camera: Any) -> torch.Tensor | None:
    """The native record of a perspective or orthographic camera as a (21,) float64 tensor (None for another camera).

    The order is ``TrtCamera``'s: kind, width, raster scale (2), raster offset (2), world (12), lens
    radius, focus distance, near clip; the op ``torchrt::camera_rays`` takes it as a tensor so that
    it stays a pure function of its inputs.
    """
    if isinstance(camera, PerspectiveCamera):
        kind, lens, focus, near = 0, camera.lens_radius, camera.focus_distance, 0.0
    elif isinstance(camera, OrthographicCamera):
        kind, lens, focus, near = 1, 0.0, 1.0, camera.near_clip
    else:
        return None
    cfr = camera.camera_from_raster()
    world = camera.world_from_camera.to(torch.float64)[:3, :4].reshape(-1).tolist()
    values = [kind, camera.width, float(cfr[0, 0]), float(cfr[1, 1]), float(cfr[0, 3]), float(cfr[1, 3]), *world,
              float(lens), float(focus), float(near)]  # fmt: skip
    return torch.tensor(values, dtype=torch.float64)


def _record(camera: torch.Tensor) -> TrtCamera:
    v = camera.tolist()
    return TrtCamera(int(v[0]), int(v[1]), _D2(v[2], v[3]), _D2(v[4], v[5]), (ctypes.c_double * 12)(*v[6:18]),
                     v[18], v[19], v[20])  # fmt: skip


def camera_rays(
    camera: Any, sampler: Sampler, pixel: torch.Tensor, index: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor] | None:
    """``camera.generate_rays(pixel, sampler.get_2d(pixel, index, 0), sampler.get_2d(pixel, index, 2))`` natively.

    Runs ``torch.ops.torchrt.camera_rays`` (fake kernel included, so it traces under ``torch.compile``).

    Returns:
        ``(origin, direction)`` (N,3) float32, or None where the camera has no native record or the
        lanes are not on the CPU (the caller then takes the tensor code).

    Raises:
        ValueError: ``pixel`` and ``index`` not both (N,).
        NativeError: the native library is unavailable or refused the call.
    """
    rec = pack_camera(camera)
    if rec is None or pixel.device.type != "cpu":
        return None
    n = pixel.shape[0]
    if pixel.shape != (n,) or index.shape != (n,):
        shapes = f"{tuple(pixel.shape)} and {tuple(index.shape)}"
        raise ValueError(f"camera rays: pixel and index must be (N,), got {shapes}")
    return torch.ops.torchrt.camera_rays(rec, sampler_tensor(sampler), pixel.to(torch.int64), index.to(torch.int64))


def _camera_rays_cpu(
    camera: torch.Tensor, sampler: torch.Tensor, pixel: torch.Tensor, index: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    if camera.shape != (21,) or camera.dtype != torch.float64:
        got = f"{tuple(camera.shape)} {camera.dtype}"
        raise ValueError(f"camera_rays: camera must be the (21,) float64 record of pack_camera, got {got}")
    n = pixel.shape[0]
    if pixel.shape != (n,) or index.shape != (n,) or pixel.dtype != torch.int64 or index.dtype != torch.int64:
        raise ValueError("camera_rays: pixel and index must be (N,) int64")
    pix, idx = pixel.contiguous(), index.contiguous()
    origin, direction = torch.empty(n, 3), torch.empty(n, 3)
    fn = function("trt_camera_rays", [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64, ctypes.c_void_p,
                                      ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int])  # fmt: skip
    if n:
        crec, srec = _record(camera), sampler_record(sampler)
        call(fn, ctypes.byref(crec), ctypes.byref(srec), n, pix.data_ptr(), idx.data_ptr(), origin.data_ptr(),
             direction.data_ptr(), torch.get_num_threads())  # fmt: skip
    return origin, direction


_LIBRARY = torch.library.Library("torchrt", "FRAGMENT")
_LIBRARY.define("camera_rays(Tensor camera, Tensor sampler, Tensor pixel, Tensor index) -> (Tensor, Tensor)")
_LIBRARY.impl("camera_rays", _camera_rays_cpu, "CPU")


@torch.library.register_fake("torchrt::camera_rays")
def _camera_rays_fake(camera, sampler, pixel, index):
    n = pixel.shape[0]
    return pixel.new_empty((n, 3), dtype=torch.float32), pixel.new_empty((n, 3), dtype=torch.float32)
