"""The fused CPU kernels of the denoisers (``csrc/filters.cpp``): edge-aware tap sums and reprojection.

The tensor code of :mod:`denoise.guides` and :mod:`denoise.reprojection` is the portable path and
the reference; on CPU float32 tensors the same computations run here in one pass over the image
(about 10x faster at 720p; ``benchmarks/RESULTS.md``). ``exp`` and ``log`` are polynomials
(relative error about 2e-7), so results agree with the tensor path to about 1e-5 relative, not
bit for bit; ``tests/denoise/test_native_kernels.py`` holds them to that.

Every wrapper checks what the kernel will read before it takes a pointer: 4-D CPU float32 tensors of
the batch, height and width of the first argument (no broadcasting: the callers in
:mod:`denoise.guides`, :mod:`denoise.filters` and :mod:`denoise.reprojection` expand a batch of 1 or
take the tensor path), the channel count the kernel reads, and an image small enough for its int32
pixel indices (``H * W < 2^31``); anything else is a ValueError naming the argument and its shape.
The kernels' own checks (``require`` in ``csrc/filters.cpp``) stay behind them as the last line.

Loading follows torchrt's own native library (:mod:`torchrt.native.build` names, hashes and
checks both against the CPU): the library ``make setup`` built next to this file (``setup.py``),
when its build record matches the source and this CPU has the extensions it was built for; else a
one-time build with the system C++ compiler into ``~/.cache/torchrt/native`` (about 1 s); else None
and the tensor path. ``DENOISE_NATIVE=0`` turns the kernels off.
"""

from __future__ import annotations

import ctypes
import importlib.machinery
import operator
import os
import threading
import warnings
from collections.abc import Sequence
from pathlib import Path

import torch

from torchrt.native import build

__all__ = [
    "MAX_PIXELS", "available", "edge_aware_native", "enabled", "guides_native", "library", "luminance_terms_native",
    "reproject_native", "usable",
]  # fmt: skip

_HERE = Path(__file__).resolve().parent
_ABI_VERSION = 2
_P, _I, _F = ctypes.c_void_p, ctypes.c_int, ctypes.c_float


def spec() -> build.LibrarySpec:
    """The filters library's :class:`~torchrt.native.build.LibrarySpec` (``csrc/flags.py``)."""
    return build.load_spec(_HERE / "csrc" / "flags.py")


class _State:
    lib: ctypes.CDLL | None = None
    tried = False
    error: str | None = None
    lock = threading.Lock()


def _open(path: Path) -> ctypes.CDLL | str:
    try:
        lib = ctypes.CDLL(str(path))
        lib.dn_version.restype = ctypes.c_int
        lib.dn_source_hash.restype = ctypes.c_char_p
        lib.dn_last_error.restype = ctypes.c_char_p
        lib.dn_edge_aware.restype = ctypes.c_int
        lib.dn_edge_aware.argtypes = [_P, _I, _P, _P, _P, _P, _P, _P, _P, _P, _P, _P, _P, _P, _I, _F, _I, _F, _F,
                                      _I, _I, _I, _P, _P, _I]  # fmt: skip
        lib.dn_luminance_terms.restype = ctypes.c_int
        lib.dn_luminance_terms.argtypes = [_P, _P, _I, _I, _I, _F, _F, _P, _P, _I]
        lib.dn_guides.restype = ctypes.c_int
        lib.dn_guides.argtypes = [_P, _P, _I, _I, _I, _F, _P, _P, _P, _P, _P, _I]
        lib.dn_reproject.restype = ctypes.c_int
        lib.dn_reproject.argtypes = [_P, _I, _P, _P, _P, _P, _P, _P, _P, _P, _I, _I, _I, _F, _F, _F, _P, _P, _P, _I]
    except (OSError, AttributeError) as exc:
        return f"{path}: {exc}"
    if lib.dn_version() != _ABI_VERSION or lib.dn_source_hash().decode() != build.recorded_hash(path):
        return f"{path}: built from another source"
    return lib


def library() -> ctypes.CDLL | None:
    """The loaded kernels (built once into the cache if needed), or None with one warning."""
    if _State.tried:
        return _State.lib
    with _State.lock:
        if _State.tried:
            return _State.lib
        allow = os.environ.get("TORCHRT_NATIVE_BUILD", "1") != "0"
        packaged = [_HERE / f"_filters{s}" for s in importlib.machinery.EXTENSION_SUFFIXES]
        path, reasons = build.find_library(spec(), packaged, allow_build=allow)
        got = _open(path) if path is not None else None
        if isinstance(got, ctypes.CDLL):
            _State.lib = got
        else:
            if isinstance(got, str):
                reasons.append(got)
            _State.error = "; ".join(reasons) or "no library found"
            warnings.warn(f"denoise: the native filter kernels are unavailable ({_State.error}); using tensor code",
                          RuntimeWarning, stacklevel=2)  # fmt: skip
        _State.tried = True
        return _State.lib


def _call(fn: object, *args: object) -> None:
    """Call a kernel; a non-zero status raises RuntimeError with the kernel's message."""
    if fn(*args) != 0:  # type: ignore[operator]
        lib = library()
        raise RuntimeError(f"denoise native kernel: {lib.dn_last_error().decode() if lib else 'unavailable'}")


def enabled() -> bool:
    """Whether the kernels are switched on (``DENOISE_NATIVE``, default on)."""
    return os.environ.get("DENOISE_NATIVE", "1").strip().lower() not in ("0", "false", "no", "off")


def available() -> bool:
    """Whether the kernels load on this machine."""
    return library() is not None


def usable(*tensors: torch.Tensor | None) -> bool:
    """True where the kernels apply: switched on, loaded, and every tensor a CPU float32 tensor."""
    ts = [t for t in tensors if t is not None]
    if not enabled() or not all(t.device.type == "cpu" and t.dtype == torch.float32 for t in ts):
        return False
    if any(t.requires_grad for t in ts):
        return False
    return library() is not None


#: The kernels index the pixels of one image plane in int32 (``require_image`` in csrc/filters.cpp).
MAX_PIXELS = 1 << 31


def _c(t: torch.Tensor | None) -> torch.Tensor | None:
    return None if t is None else t.contiguous()


def _ptr(t: torch.Tensor | None) -> int | None:
    return None if t is None else t.data_ptr()


def _shape(t: torch.Tensor) -> list[int]:
    return list(t.shape)


def _check_image(
    kernel: str, name: str, t: torch.Tensor, b: int, c: int | None, h: int, w: int, any_dtype: bool = False
) -> None:
    """Raise ValueError unless ``t`` is a CPU float32 ``(b, c, h, w)`` tensor (``c`` None: any channel count).

    What every pointer a kernel receives must be: the kernels read planar float32 buffers of exactly
    these sizes (the wrappers make them contiguous). Checked before any ``data_ptr`` is taken.
    """
    want = [b, "C" if c is None else c, h, w]
    if t.ndim != 4 or (t.shape[0], t.shape[2], t.shape[3]) != (b, h, w) or (c is not None and t.shape[1] != c):
        raise ValueError(f"{kernel}: {name} must have shape {want}, got {_shape(t)}")
    if (t.dtype != torch.float32 and not any_dtype) or t.device.type != "cpu":
        raise ValueError(f"{kernel}: {name} must be a float32 CPU tensor, got {t.dtype} on {t.device}")


def _check_size(kernel: str, b: int, h: int, w: int) -> None:
    """Raise ValueError where an image is beyond the kernels' int32 pixel indices (``H * W < 2^31``)."""
    if h * w >= MAX_PIXELS:
        raise ValueError(f"{kernel}: a {h}x{w} image has {h * w} pixels, the kernels index at most 2^31 - 1")


def _int32(kernel: str, name: str, value: int) -> int:
    try:
        v = operator.index(value)
    except TypeError:
        raise ValueError(f"{kernel}: {name} must be an integer, got {value!r}") from None
    if not -MAX_PIXELS < v < MAX_PIXELS:
        raise ValueError(f"{kernel}: {name} must fit an int32, got {v}")
    return v


def edge_aware_native(
    values: torch.Tensor,
    depth: torch.Tensor,
    gradient: torch.Tensor,
    normal: torch.Tensor,
    label: torch.Tensor,
    depth_eps: torch.Tensor,
    taps: Sequence[tuple[int, int, float]],
    center: float,
    stride: int,
    depth_scale: float,
    sigma_n: float,
    variance: torch.Tensor | None = None,
    lum: torch.Tensor | None = None,
    neg_inv_l: torch.Tensor | None = None,
    active: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """:func:`denoise.guides.edge_aware_average` in one native pass (same arguments, CPU float32).

    Every tensor has the batch, height and width of ``values`` ``(B, C, H, W)``, ``C >= 1`` (the guides
    are not broadcast here; :func:`~denoise.guides.edge_aware_average` expands a guide batch of 1);
    ``lum`` and ``neg_inv_l`` come together. ``active`` is ``(H, W)`` or ``(B, H, W)`` bool: pixels
    outside it keep their input values.

    Raises:
        ValueError: a shape, dtype or device other than these, or an image beyond ``H * W < 2^31``.
    """
    k = "edge_aware_native"
    if values.ndim != 4:
        raise ValueError(f"{k}: values must be (B, C, H, W), got {_shape(values)}")
    b, c, h, w = values.shape
    _check_image(k, "values", values, b, None, h, w)
    if c < 1:
        raise ValueError(f"{k}: values need at least one channel, got {_shape(values)}")
    for name, t, ch in (("depth", depth, 1), ("gradient", gradient, 2), ("normal", normal, 3), ("label", label, 1),
                        ("depth_eps", depth_eps, 1), ("variance", variance, 1), ("lum", lum, 1),
                        ("neg_inv_l", neg_inv_l, 1)):  # fmt: skip
        if t is not None:
            _check_image(k, name, t, b, ch, h, w)
    if (lum is None) != (neg_inv_l is None):
        given = "lum" if neg_inv_l is None else "neg_inv_l"
        raise ValueError(f"{k}: lum and neg_inv_l come together (got only {given})")
    if active is not None and (active.dtype != torch.bool or active.device.type != "cpu"
                               or tuple(active.shape) not in ((h, w), (1, h, w), (b, h, w))):  # fmt: skip
        raise ValueError(f"{k}: active must be a CPU bool (H, W) or (B, H, W) mask, got {active.dtype} "
                         f"{_shape(active)} for values {_shape(values)}")  # fmt: skip
    _check_size(k, b, h, w)
    stride = _int32(k, "stride", stride)
    if stride < 1:
        raise ValueError(f"{k}: stride must be >= 1, got {stride}")
    for ty, tx, _ in taps:
        _int32(k, "a tap offset", ty), _int32(k, "a tap offset", tx)
    if values.numel() == 0:
        return values.clone(), None if variance is None else variance.clone()
    lib = library()
    if lib is None:
        raise RuntimeError(f"denoise native kernel: unavailable ({_State.error})")
    vals, var, lm, nil = _c(values), _c(variance), _c(lum), _c(neg_inv_l)
    z, g, n, lab, eps = _c(depth), _c(gradient), _c(normal), _c(label), _c(depth_eps)
    act = None
    if active is not None:
        act = active.expand(b, h, w).to(torch.uint8).contiguous()
    ty = torch.tensor([t[0] for t in taps], dtype=torch.int32)
    tx = torch.tensor([t[1] for t in taps], dtype=torch.int32)
    tw = torch.tensor([t[2] for t in taps], dtype=torch.float32)
    out = torch.empty_like(vals)
    out_var = torch.empty_like(var) if var is not None else None
    _call(lib.dn_edge_aware, _ptr(vals), c, _ptr(var), _ptr(lm), _ptr(nil), _ptr(z), _ptr(g), _ptr(n), _ptr(lab),
          _ptr(eps), _ptr(act), _ptr(ty), _ptr(tx), _ptr(tw), len(taps), float(center), int(stride),
          float(depth_scale), float(sigma_n), b, h, w, _ptr(out), _ptr(out_var), torch.get_num_threads())  # fmt: skip
    return out, out_var


def reproject_native(
    history: torch.Tensor,
    history_len: torch.Tensor,
    motion: torch.Tensor,
    depth: torch.Tensor,
    normal: torch.Tensor,
    prev_depth: torch.Tensor,
    prev_normal: torch.Tensor,
    mesh_id: torch.Tensor | None,
    prev_mesh_id: torch.Tensor | None,
    depth_threshold: float,
    normal_threshold: float,
    min_weight: float,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """:func:`denoise.reprojection.reproject` in one native pass: ``(history, valid, history_len)``.

    Every tensor has the batch, height and width of ``history`` ``(B, C, H, W)``, ``C >= 1``; the mesh
    ids may have any real dtype (compared as float32) and are used only when both are given.

    Raises:
        ValueError: a shape, dtype or device other than these, or an image beyond ``H * W < 2^31``.
    """
    k = "reproject_native"
    if history.ndim != 4:
        raise ValueError(f"{k}: history must be (B, C, H, W), got {_shape(history)}")
    b, c, h, w = history.shape
    _check_image(k, "history", history, b, None, h, w)
    if c < 1:
        raise ValueError(f"{k}: history needs at least one channel, got {_shape(history)}")
    for name, t, ch in (("history_len", history_len, 1), ("motion", motion, 2), ("depth", depth, 1),
                        ("normal", normal, 3), ("prev_depth", prev_depth, 1),
                        ("prev_normal", prev_normal, 3)):  # fmt: skip
        _check_image(k, name, t, b, ch, h, w)
    ids = [mesh_id, prev_mesh_id] if mesh_id is not None and prev_mesh_id is not None else [None, None]
    for name, t in zip(("mesh_id", "prev_mesh_id"), ids, strict=True):
        if t is not None:
            _check_image(k, name, t, b, 1, h, w, any_dtype=True)
    _check_size(k, b, h, w)
    valid = torch.zeros((b, 1, h, w), dtype=torch.uint8)
    if history.numel() == 0:
        return torch.zeros_like(history), valid.bool(), torch.zeros_like(history_len)
    lib = library()
    if lib is None:
        raise RuntimeError(f"denoise native kernel: unavailable ({_State.error})")
    args = [_c(x) for x in (history, history_len, motion, depth, normal, prev_depth, prev_normal)]
    idf = [None if x is None else _c(x.to(torch.float32)) for x in ids]
    out = torch.empty_like(args[0])
    out_len = torch.empty_like(args[1])
    _call(lib.dn_reproject, args[0].data_ptr(), c, *(_ptr(x) for x in args[1:]), *(_ptr(x) for x in idf), b, h, w,
          float(depth_threshold), float(normal_threshold), float(min_weight), out.data_ptr(), out_len.data_ptr(),
          valid.data_ptr(), torch.get_num_threads())  # fmt: skip
    return out, valid.bool(), out_len


def luminance_terms_native(
    illumination: torch.Tensor, variance: torch.Tensor, sigma_l: float, lum_eps: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """The luminance terms of the a-trous weights of a 3-channel image (as ``denoise.filters`` makes them).

    ``illumination`` is ``(B, 3, H, W)`` and ``variance`` ``(B, 1, H, W)``, CPU float32.

    Returns ``(lum, -1 / (sigma_l sqrt(g3x3 Var) + eps_l))``.

    Raises:
        ValueError: other shapes, dtypes or devices, or an image beyond ``H * W < 2^31``.
    """
    k = "luminance_terms_native"
    if illumination.ndim != 4:
        raise ValueError(f"{k}: illumination must be (B, 3, H, W), got {_shape(illumination)}")
    b, _, h, w = illumination.shape
    _check_image(k, "illumination", illumination, b, 3, h, w)
    _check_image(k, "variance", variance, b, 1, h, w)
    _check_size(k, b, h, w)
    lum, nil = torch.empty((b, 1, h, w)), torch.empty((b, 1, h, w))
    if lum.numel() == 0:
        return lum, nil
    lib = library()
    if lib is None:
        raise RuntimeError(f"denoise native kernel: unavailable ({_State.error})")
    il, var = illumination.contiguous(), variance.contiguous()
    _call(lib.dn_luminance_terms, il.data_ptr(), var.data_ptr(), b, h, w, float(sigma_l), float(lum_eps),
          lum.data_ptr(), nil.data_ptr(), torch.get_num_threads())  # fmt: skip
    return lum, nil


def guides_native(
    depth: torch.Tensor, normal: torch.Tensor, depth_eps: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """:func:`denoise.guides.make_guides` without the slope table: ``(depth, gradient, normal, label, depth_eps)``.

    ``depth`` is ``(B, 1, H, W)`` and ``normal`` ``(B, 3, H, W)``, CPU float32 (no broadcasting here:
    :func:`~denoise.guides.make_guides` expands a batch of 1).

    Raises:
        ValueError: other shapes, dtypes or devices, or an image beyond ``H * W < 2^31``.
    """
    k = "guides_native"
    if depth.ndim != 4:
        raise ValueError(f"{k}: depth must be (B, 1, H, W), got {_shape(depth)}")
    b, _, h, w = depth.shape
    _check_image(k, "depth", depth, b, 1, h, w)
    _check_image(k, "normal", normal, b, 3, h, w)
    _check_size(k, b, h, w)
    z, lab, eps = torch.empty((b, 1, h, w)), torch.empty((b, 1, h, w)), torch.empty((b, 1, h, w))
    grad, n = torch.empty((b, 2, h, w)), torch.empty((b, 3, h, w))
    if z.numel() == 0:
        return z, grad, n, lab, eps
    lib = library()
    if lib is None:
        raise RuntimeError(f"denoise native kernel: unavailable ({_State.error})")
    z_in, n_in = depth.contiguous(), normal.contiguous()
    _call(lib.dn_guides, z_in.data_ptr(), n_in.data_ptr(), b, h, w, float(depth_eps), z.data_ptr(), grad.data_ptr(),
          n.data_ptr(), lab.data_ptr(), eps.data_ptr(), torch.get_num_threads())  # fmt: skip
    return z, grad, n, lab, eps
