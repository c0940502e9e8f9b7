"""torchrt's native library on the CPU: one compiled library, loaded once, its calls checked.

The library (``torchrt/native/_kernels*.so``) links the C++ of several packages
(:mod:`torchrt.native.sources` lists them): the ray queries (``geometry/csrc``), the light BVH
(``lights/csrc``) and the shading kernels. Each package's Python wrapper declares the functions it
calls (:func:`function`) and calls them through :func:`call`, which turns a failed call's status
into a :class:`NativeError` carrying the C++ message (no C++ exception ever reaches the Python
process as a crash).

Loading (:func:`library`), once per process and under a lock, so that a second thread waits for
the first one's build instead of taking the tensor path: the library ``make setup`` built next to
this file (``setup.py``), when its sources match and this CPU has the instruction-set extensions it
was built for; else a run-time build into ``~/.cache/torchrt/native`` (a few seconds with the system
C++ compiler; ``TORCHRT_NATIVE_BUILD=0`` forbids it); else one warning and ``None`` (callers then
use the tensor code). :mod:`torchrt.native.build` decides names, hashes and CPU checks.

``import torchrt`` compiles and loads nothing: the library loads on the first native call.

Example:
    >>> from torchrt import native
    >>> native.available() in (True, False)
    True
"""

from __future__ import annotations

import ctypes
import importlib.machinery
import os
import threading
import warnings
from pathlib import Path
from typing import Any

from torchrt.native import build

__all__ = ["NativeError", "available", "call", "function", "library", "library_path", "load_error", "spec"]

_HERE = Path(__file__).resolve().parent
#: The ABI version the Python wrappers are written for (``trt_version`` in csrc/pool.cpp).
ABI_VERSION = 6


class NativeError(RuntimeError):
    """A native call failed (bad arguments caught by the library's own checks, or memory)."""


class _State:
    lib: ctypes.CDLL | None = None
    tried = False
    error: str | None = None
    path: Path | None = None
    lock = threading.Lock()
    declared: dict[str, Any] = {}  # noqa: RUF012 (one process-wide table)


def spec() -> build.LibrarySpec:
    """The library's :class:`~torchrt.native.build.LibrarySpec` (sources, headers, flags)."""
    return build.load_spec(_HERE / "sources.py")


def _packaged() -> list[Path]:
    return [_HERE / f"_kernels{suffix}" for suffix in importlib.machinery.EXTENSION_SUFFIXES]


def _open(path: Path) -> ctypes.CDLL | str:
    """The library at ``path`` if it opens and speaks this ABI with the expected hash; otherwise why not."""
    try:
        lib = ctypes.CDLL(str(path))
        lib.trt_version.restype = ctypes.c_int
        lib.trt_source_hash.restype = ctypes.c_char_p
        lib.trt_last_error.restype = ctypes.c_char_p
    except (OSError, AttributeError) as exc:
        return f"{path}: {exc}"
    if lib.trt_version() != ABI_VERSION:
        return f"{path}: ABI version {lib.trt_version()}, expected {ABI_VERSION}"
    got = lib.trt_source_hash().decode()
    if got != build.recorded_hash(path):
        return f"{path}: reports build {got}, its build record says {build.recorded_hash(path)}"
    return lib


def library() -> ctypes.CDLL | None:
    """The loaded library, building it once into the cache if needed; None (with one warning) if impossible."""
    if _State.tried:
        return _State.lib
    with _State.lock:
        if _State.tried:
            return _State.lib
        allow = os.environ.get("TORCHRT_NATIVE_BUILD", "1") != "0"
        s = spec()
        reasons: list[str] = []
        candidates = _packaged()
        while True:
            path, why = build.find_library(s, candidates, allow_build=allow)
            reasons += why
            if path is None:
                break
            got = _open(path)
            if isinstance(got, ctypes.CDLL):
                _State.lib, _State.path = got, path
                break
            reasons.append(got)
            if path not in candidates:  # a cached build that does not open: nothing more to try
                break
            candidates = [c for c in candidates if c != path]
        if _State.lib is None:
            _State.error = "; ".join(reasons) or "no library found"
            warnings.warn(
                f"torchrt: the native kernels are unavailable ({_State.error}); using the tensor code. "
                "Run `make setup` to build them.",
                RuntimeWarning,
                stacklevel=2,
            )
        _State.tried = True
        return _State.lib


def available() -> bool:
    """Whether the native library loads on this machine."""
    return library() is not None


def load_error() -> str | None:
    """Why the library did not load (None when it did, or before the first attempt)."""
    return _State.error


def library_path() -> Path | None:
    """The file the library was loaded from."""
    return _State.path


def function(name: str, argtypes: list[Any]) -> Any:
    """The library's function ``name`` with its ``argtypes`` declared (status-returning, ``int``), once.

    Raises:
        NativeError: the library is unavailable.
    """
    fn = _State.declared.get(name)
    if fn is not None:
        return fn
    lib = library()
    if lib is None:
        raise NativeError(f"the native kernels are unavailable: {load_error()}")
    fn = getattr(lib, name)
    fn.restype = ctypes.c_int
    fn.argtypes = argtypes
    _State.declared[name] = fn
    return fn


def call(fn: Any, *args: Any) -> None:
    """Call a function from :func:`function`; a non-zero status raises :class:`NativeError` with its message."""
    if fn(*args) != 0:
        lib = library()
        message = lib.trt_last_error().decode(errors="replace") if lib is not None else "unknown error"
        raise NativeError(f"{fn.__name__}: {message}")
