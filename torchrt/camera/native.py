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
from torchrt.sampling.native import pack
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


def pack_camera(camera: Any) -> TrtCamera | None:
    """The native record of a perspective or orthographic camera (None for any other camera)."""
    if isinstance(camera, PerspectiveCamera):
        kind, lens, focus, near = 0, camera.lens_radius, camera.focus_distance, 0.0
    elif isinstance(camera, OrthographicCamera):
        kind, lens, focus, near = 1, 0.0, 1.0, camera.near_clip
    else:
        return None
    cfr = camera.camera_from_raster()
    world = camera.world_from_camera.to(torch.float64)[:3, :4].reshape(-1).tolist()
    return TrtCamera(
        kind, camera.width, _D2(float(cfr[0, 0]), float(cfr[1, 1])), _D2(float(cfr[0, 3]), float(cfr[1, 3])),
        (ctypes.c_double * 12)(*world), float(lens), float(focus), float(near),
    )  # fmt: skip


def camera_rays(
    camera: Any, sampler: Sampler, pixel: torch.Tensor, index: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor] | None:
    """``camera.generate_rays(pixel, sampler.get_2d(pixel, index, 0), sampler.get_2d(pixel, index, 2))`` natively.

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
    pix, idx = pixel.to(torch.int64).contiguous(), index.to(torch.int64).contiguous()
    origin, direction = torch.empty(n, 3), torch.empty(n, 3)
    fn = function("trt_camera_rays", [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64, ctypes.c_void_p,
                                      ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int])  # fmt: skip
    if n:
        srec = pack(sampler)
        call(fn, ctypes.byref(rec), ctypes.byref(srec), n, pix.data_ptr(), idx.data_ptr(), origin.data_ptr(),
             direction.data_ptr(), torch.get_num_threads())  # fmt: skip
    return origin, direction
