"""The fused CPU kernels of the denoisers (``csrc/filters.cpp``): edge-aware tap sums and reprojection.

The tensor code of :mod:`denoise.guides` and :mod:`denoise.reprojection` is the portable path and
the reference; on CPU float32 tensors the same computations run here in one pass over the image
(about 10x faster at 720p; ``benchmarks/RESULTS.md``). ``exp`` and ``log`` are polynomials
(relative error about 2e-7), so results agree with the tensor path to about 1e-5 relative, not
bit for bit; ``tests/denoise/test_native_kernels.py`` holds them to that.

Loading follows torchrt's own native library (:mod:`torchrt.native.build` names, hashes and
checks both against the CPU): the library ``make setup`` built next to this file (``setup.py``),
when its build record matches the source and this CPU has the extensions it was built for; else a
one-time build with the system C++ compiler into ``~/.cache/torchrt/native`` (about 1 s); else None
and the tensor path. ``DENOISE_NATIVE=0`` turns the kernels off.
"""

from __future__ import annotations

import ctypes
import importlib.machinery
import os
import threading
import warnings
from collections.abc import Sequence
from pathlib import Path

import torch

from torchrt.native import build

__all__ = [
    "available", "edge_aware_native", "enabled", "guides_native", "library", "luminance_terms_native",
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


def _c(t: torch.Tensor | None) -> torch.Tensor | None:
    return None if t is None else t.contiguous()


def _ptr(t: torch.Tensor | None) -> int | None:
    return None if t is None else t.data_ptr()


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

    ``active`` is ``(H, W)`` or ``(B, H, W)`` bool: pixels outside it keep their input values.
    """
    lib = library()
    assert lib is not None
    b, c, h, w = values.shape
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
    """:func:`denoise.reprojection.reproject` in one native pass: ``(history, valid, history_len)``."""
    lib = library()
    assert lib is not None
    b, c, h, w = history.shape
    args = [_c(x) for x in (history, history_len, motion, depth, normal, prev_depth, prev_normal)]
    ids = [_c(x.to(torch.float32)) if x is not None else None for x in (mesh_id, prev_mesh_id)]
    if ids[0] is None or ids[1] is None:
        ids = [None, None]
    out = torch.empty_like(args[0])
    out_len = torch.empty_like(args[1])
    valid = torch.empty((b, 1, h, w), dtype=torch.uint8)
    _call(lib.dn_reproject, args[0].data_ptr(), c, *(_ptr(x) for x in args[1:]), *(_ptr(x) for x in ids), b, h, w,
          float(depth_threshold), float(normal_threshold), float(min_weight), out.data_ptr(), out_len.data_ptr(),
          valid.data_ptr(), torch.get_num_threads())  # fmt: skip
    return out, valid.bool(), out_len


def luminance_terms_native(
    illumination: torch.Tensor, variance: torch.Tensor, sigma_l: float, lum_eps: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """The luminance terms of the a-trous weights of a 3-channel image (as ``denoise.filters`` makes them).

    Returns ``(lum, -1 / (sigma_l sqrt(g3x3 Var) + eps_l))``.
    """
    lib = library()
    assert lib is not None
    b, _, h, w = illumination.shape
    il, var = illumination.contiguous(), variance.contiguous()
    lum, nil = torch.empty_like(var), torch.empty_like(var)
    _call(lib.dn_luminance_terms, il.data_ptr(), var.data_ptr(), b, h, w, float(sigma_l), float(lum_eps),
          lum.data_ptr(), nil.data_ptr(), torch.get_num_threads())  # fmt: skip
    return lum, nil


def guides_native(
    depth: torch.Tensor, normal: torch.Tensor, depth_eps: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """:func:`denoise.guides.make_guides` without the slope table: ``(depth, gradient, normal, label, depth_eps)``."""
    lib = library()
    assert lib is not None
    b, _, h, w = depth.shape
    z_in, n_in = depth.contiguous(), normal.contiguous()
    z, lab, eps = torch.empty_like(z_in), torch.empty_like(z_in), torch.empty_like(z_in)
    grad, n = torch.empty((b, 2, h, w)), torch.empty_like(n_in)
    _call(lib.dn_guides, z_in.data_ptr(), n_in.data_ptr(), b, h, w, float(depth_eps), z.data_ptr(), grad.data_ptr(),
          n.data_ptr(), lab.data_ptr(), eps.data_ptr(), torch.get_num_threads())  # fmt: skip
    return z, grad, n, lab, eps
