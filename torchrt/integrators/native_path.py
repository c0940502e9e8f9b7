"""The path tracer on the CPU in the native library: whole paths in one call, or the stages one by one.

Two ways to run :func:`torchrt.integrators.path.shade_path` natively, both computing what its
tensor stages compute (``tests/integrators/test_native_path.py`` holds them together):

* ``fused`` (:class:`NativePath`): one call of ``trt_path_trace`` (``csrc/path.cpp``) shades a batch of
  camera rays to the end of their paths; a thread takes a chunk of a few hundred lanes and runs
  every bounce over arrays that stay in its cache, calling the ray traversal, the light set, the
  materials and the sampler per lane. No intermediate tensor is made.
* ``staged`` (:func:`staged_parts`): the tensor loop of :func:`~torchrt.integrators.path.shade_path`
  with its light set, material table and sampler answered by the native stage kernels
  (:class:`~torchrt.lights.native.NativeLights`, :class:`~torchrt.materials.native.NativeMaterials`,
  :func:`torchrt.sampling.native.get_pairs`): one native call per stage and bounce.

Both need a float32 CPU scene on the native accelerator; :func:`native_unavailable` says why not.
"""

from __future__ import annotations

import ctypes
import itertools
import os
import weakref
from typing import Any

import torch

from torchrt.lights.lightset import LightSet
from torchrt.lights.native import NativeLights
from torchrt.materials.native import NativeMaterials
from torchrt.materials.table import MaterialTable
from torchrt.native import call, function, library, load_error
from torchrt.sampling import native as native_samplers
from torchrt.sampling.samplers import BOUNCE_DIMENSIONS, CAMERA_DIMENSIONS, Sampler

__all__ = [
    "SHADING", "NativePath", "TrtGeometry", "native_unavailable", "resolve_shading", "staged_parts", "staged_sampler",
]  # fmt: skip

#: The ways to run the path tracer: ``auto`` (``fused`` where it can run, else ``tensor``), ``fused``,
#: ``staged`` and ``tensor`` (the reference, and the path on CUDA, in float64 and under autograd).
SHADING = ("auto", "fused", "staged", "tensor")
#: Lanes per work item of the fused kernel (benchmarks/RESULTS.md: 256 against 64-4096).
DEFAULT_CHUNK = 256
_P = ctypes.c_void_p
_STRATEGIES = ("mis", "light", "bsdf")


class TrtGeometry(ctypes.Structure):
    """``TrtGeometry`` of ``torchrt/scene/csrc/interaction.h``."""

    _fields_ = [
        ("tri", _P), ("tri_normals", _P), ("tri_has_normals", _P), ("tri_uv", _P), ("tri_has_uv", _P),
        ("tri_polar_uv", _P), ("sph_center", _P), ("sph_radius", _P), ("sph_to_local", _P), ("prim_shape", _P),
        ("num_tri", ctypes.c_int64), ("num_sph", ctypes.c_int64),
    ]  # fmt: skip


class TrtPathOptions(ctypes.Structure):
    """``TrtPathOptions`` of ``csrc/path.cpp``."""

    _fields_ = [
        ("max_depth", ctypes.c_int32), ("rr_depth", ctypes.c_int32), ("strategy", ctypes.c_int32),
        ("hide_emitters", ctypes.c_int32), ("hide_specular", ctypes.c_int32), ("regularize", ctypes.c_int32),
        ("with_uv", ctypes.c_int32), ("chunk", ctypes.c_int32), ("forward", ctypes.c_float * 3),
        ("camera_dims", ctypes.c_int32), ("bounce_dims", ctypes.c_int32),
    ]  # fmt: skip


class TrtPathOutputs(ctypes.Structure):
    """``TrtPathOutputs`` of ``csrc/path.cpp``."""

    _fields_ = [(name, _P) for name in ("color", "indirect", "albedo", "normal", "depth", "position", "mesh_id",
                                        "emission")]  # fmt: skip


def native_unavailable(scene: Any) -> str | None:
    """Why the native path tracer cannot shade ``scene`` here (None when it can).

    It needs the native library, a float32 CPU scene and the native ray accelerator (whose arrays
    it traverses itself); ``TORCHRT_NATIVE=0`` switches it off.
    """
    if os.environ.get("TORCHRT_NATIVE", "1").strip().lower() in ("0", "false", "no", "off"):
        return "TORCHRT_NATIVE=0 switches the native shading off"
    if scene.device.type != "cpu" or scene.dtype != torch.float32:
        return f"it shades float32 scenes on the CPU, this one is {scene.dtype} on {scene.device}"
    if library() is None:
        return f"the native library is unavailable ({load_error()})"
    if scene.native_accel is None:
        return f"the scene's rays run on the {scene.accel} accelerator, not the native one"
    return None


def resolve_shading(requested: str, scene: Any) -> str:
    """``fused``, ``staged`` or ``tensor``: what ``requested`` (one of :data:`SHADING`) comes to for ``scene``.

    Raises:
        ValueError: an unknown name, or ``fused``/``staged`` where they cannot run (the message says why).
    """
    if requested not in SHADING:
        raise ValueError(f"unknown shading {requested!r}; available: {', '.join(SHADING)}")
    if requested == "tensor":
        return "tensor"
    why = native_unavailable(scene)
    if why is None:
        return "fused" if requested == "auto" else requested
    if requested == "auto":
        return "tensor"
    raise ValueError(f"shading={requested!r} cannot run: {why}; use shading='auto' or 'tensor'")


def _geometry(scene: Any, keep: list[torch.Tensor]) -> TrtGeometry:
    prims = scene.primitives()

    def ptr(t: torch.Tensor | None, dtype: torch.dtype = torch.float32) -> int | None:
        if t is None:
            return None
        c = t.detach().to(dtype).contiguous()
        if c.numel() == 0:
            c = torch.zeros(1, dtype=dtype)
        keep.append(c)
        return c.data_ptr()

    num_tri = prims.num_triangles
    return TrtGeometry(
        ptr(prims.triangles.reshape(num_tri, 9)), ptr(prims.triangle_normals.reshape(num_tri, 9)),
        ptr(prims.triangle_has_normals, torch.uint8),
        ptr(prims.triangle_uv.reshape(num_tri, 6) if prims.triangle_uv is not None else None),
        ptr(prims.triangle_has_uv, torch.uint8), ptr(prims.triangle_polar_uv, torch.uint8),
        ptr(prims.sphere_center), ptr(prims.sphere_radius),
        ptr(prims.sphere_to_local.reshape(-1, 9) if prims.sphere_to_local is not None else None),
        ptr(prims.prim_shape, torch.int64), num_tri, int(prims.sphere_center.shape[0]),
    )  # fmt: skip


class NativePath:
    """The fused native path tracer for one scene, light set and material table (records packed once).

    Args:
        scene: a float32 CPU scene on the native accelerator.
        lights: its :class:`~torchrt.lights.lightset.LightSet`.
        materials: its :class:`~torchrt.materials.table.MaterialTable`.
        chunk: lanes per work item.
    """

    def __init__(self, scene: Any, lights: LightSet, materials: MaterialTable, chunk: int = DEFAULT_CHUNK) -> None:
        why = native_unavailable(scene)
        if why is not None:
            raise ValueError(f"the native path tracer cannot run: {why}")
        self._keep: list[torch.Tensor] = []
        self.accel = scene.native_accel.record()
        self.geometry = _geometry(scene, self._keep)
        self.lights = NativeLights(lights)
        self.materials = NativeMaterials(materials)
        self.chunk = int(chunk)
        self._scene = scene  # keeps the accelerator's arrays alive
        self.handle = next(_HANDLES)
        _SCENES[self.handle] = self

    def shade(
        self, origin: torch.Tensor, direction: torch.Tensor, forward: torch.Tensor, pixel: torch.Tensor,
        index: torch.Tensor, sampler: Sampler, options: Any,
    ) -> dict[str, torch.Tensor]:  # fmt: skip
        """:func:`~torchrt.integrators.path.shade_path`'s channels for camera rays, from one native call.

        The call is the op ``torch.ops.torchrt.path_trace`` (a fake kernel gives its output shapes,
        so it traces under ``torch.compile``); this object is its ``scene`` argument, by handle.

        Raises:
            ValueError: rays that are not (N,3) float32 CPU tensors, or pixel/index of another length.
        """
        table = self.materials.table
        opts = torch.tensor([
            options.max_depth, options.rr_depth, _STRATEGIES.index(options.strategy), int(options.hide_emitters),
            int(options.hide_specular_emitters), int(options.regularize > 0 and table.num_regularized > 0),
            int(table.has_textures), self.chunk, *forward.to(torch.float32).tolist(), CAMERA_DIMENSIONS,
            BOUNCE_DIMENSIONS,
        ], dtype=torch.float64)  # fmt: skip
        outs = torch.ops.torchrt.path_trace(self.handle, native_samplers.sampler_tensor(sampler), opts, origin,
                                            direction, pixel.to(torch.int64), index.to(torch.int64))  # fmt: skip
        channels = dict(zip(PATH_OUTPUTS, outs, strict=True))
        if not options.track_indirect:
            del channels["indirect"]
        return channels

    def _trace(self, sampler: torch.Tensor, options: torch.Tensor, origin: torch.Tensor, direction: torch.Tensor,
               pixel: torch.Tensor, index: torch.Tensor) -> list[torch.Tensor]:  # fmt: skip
        """The op's CPU kernel: every channel of :data:`PATH_OUTPUTS`, (N, width) float32."""
        n = origin.shape[0]
        for name, t in (("origin", origin), ("direction", direction)):
            if t.shape != (n, 3) or t.dtype != torch.float32 or t.device.type != "cpu":
                raise ValueError(f"native path: {name} must be (N,3) float32 on the CPU, got {tuple(t.shape)} "
                                 f"{t.dtype} on {t.device}")  # fmt: skip
        if pixel.shape != (n,) or index.shape != (n,) or pixel.dtype != torch.int64 or index.dtype != torch.int64:
            raise ValueError(f"native path: pixel and index must be (N,) int64, got {tuple(pixel.shape)} and "
                             f"{tuple(index.shape)}")  # fmt: skip
        o, d, pix, idx = origin.contiguous(), direction.contiguous(), pixel.contiguous(), index.contiguous()
        out = [torch.empty(n, width) for width in PATH_OUTPUTS.values()]
        outputs = TrtPathOutputs(*(t.data_ptr() for t in out))
        v = options.tolist()
        if len(v) != 13:
            raise ValueError(f"native path: options must hold 13 numbers, got {len(v)}")
        opts = TrtPathOptions(*(int(x) for x in v[:8]), (ctypes.c_float * 3)(*v[8:11]), int(v[11]), int(v[12]))
        rec = native_samplers.sampler_record(sampler)
        fn = function("trt_path_trace", [_P] * 10 + [ctypes.c_int64, _P, ctypes.c_int])
        if n:
            call(fn, ctypes.byref(self.accel), ctypes.byref(self.geometry), ctypes.byref(self.materials.record),
                 ctypes.byref(self.lights.record), ctypes.byref(rec), ctypes.byref(opts), o.data_ptr(), d.data_ptr(),
                 pix.data_ptr(), idx.data_ptr(), n, ctypes.byref(outputs), torch.get_num_threads())  # fmt: skip
        return out


#: The fused kernel's outputs, in the op's order, with their widths.
PATH_OUTPUTS = {"color": 3, "indirect": 3, "albedo": 3, "normal": 3, "depth": 1, "position": 3, "mesh_id": 1,
                "emission": 3}  # fmt: skip
#: Live :class:`NativePath` objects by handle (the ``scene`` argument of ``torchrt::path_trace``).
_SCENES: weakref.WeakValueDictionary[int, NativePath] = weakref.WeakValueDictionary()
_HANDLES = itertools.count(1)


def _path_trace_cpu(
    scene: int, sampler: torch.Tensor, options: torch.Tensor, origin: torch.Tensor, direction: torch.Tensor,
    pixel: torch.Tensor, index: torch.Tensor,
) -> list[torch.Tensor]:  # fmt: skip
    native = _SCENES.get(scene)
    if native is None:
        raise ValueError(f"torchrt::path_trace: no live native scene has handle {scene}")
    return native._trace(sampler, options, origin, direction, pixel, index)


_LIBRARY = torch.library.Library("torchrt", "FRAGMENT")
_LIBRARY.define("path_trace(int scene, Tensor sampler, Tensor options, Tensor origin, Tensor direction, "
                "Tensor pixel, Tensor index) -> Tensor[]")  # fmt: skip
_LIBRARY.impl("path_trace", _path_trace_cpu, "CPU")


@torch.library.register_fake("torchrt::path_trace")
def _path_trace_fake(scene, sampler, options, origin, direction, pixel, index):
    n = origin.shape[0]
    return [origin.new_empty((n, width)) for width in PATH_OUTPUTS.values()]


class _StagedLights:
    """A light set whose sampling and scoring stages run natively (the rest is the tensor light set's)."""

    def __init__(self, lights: LightSet) -> None:
        self._lights = lights
        self._native = NativeLights(lights)
        self.sample_li = self._native.sample_li
        self.sample_li_split = self._native.sample_li_split
        self.hit_emission = self._native.hit_emission
        self.escape_emission = self._native.escape_emission
        self.selection_pmf = self._native.selection_pmf

    def __getattr__(self, name: str) -> Any:
        return getattr(self._lights, name)


class _StagedMaterials:
    """A material table whose eval, pdf, sample and albedo run natively (ids and flags are the table's)."""

    def __init__(self, table: MaterialTable) -> None:
        self._table = table
        self._native = NativeMaterials(table)
        self.eval_pdf = self._native.eval_pdf
        self.sample = self._native.sample
        self.albedo = self._native.albedo

    def __getattr__(self, name: str) -> Any:
        return getattr(self._table, name)


class _StagedSampler:
    """A sampler whose bounce dimensions come from the native samplers (the same bits)."""

    def __init__(self, sampler: Sampler) -> None:
        self._sampler = sampler

    def get_pairs(self, pixel: torch.Tensor, index: torch.Tensor | int, dim: int, count: int) -> torch.Tensor:
        return native_samplers.get_pairs(self._sampler, pixel, index, dim, count)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sampler, name)


def staged_parts(lights: LightSet, materials: MaterialTable) -> tuple[Any, Any]:
    """The light set and material table with their stages on the native kernels (for the staged path)."""
    return _StagedLights(lights), _StagedMaterials(materials)


def staged_sampler(sampler: Sampler) -> Any:
    """``sampler`` with :meth:`~torchrt.sampling.samplers.Sampler.get_pairs` on the native samplers."""
    return _StagedSampler(sampler)
