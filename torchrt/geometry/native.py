"""Native ray queries on the CPU: the compiled kernel behind ``Scene.trace`` and ``Scene.occluded``.

The kernel (``csrc/rays.cpp``, plain C++ with a C ABI, loaded through ctypes) does three things
over the project's own tensors:

* :func:`build_bvh_native` builds the binary SAH tree of :func:`torchrt.geometry.bvh.build_bvh`
  node for node (same bins, same splits, same order), in a fraction of the time;
* :func:`collapse` turns the binary tree into 4- or 8-wide nodes (Wald, Benthin and Boulos 2008;
  Embree's BVH8): the children of a wide node are the binary subtrees reached by repeatedly
  opening the largest internal child;
* :class:`NativeAccel` traces closest-hit and any-hit queries over the wide tree on all of
  torch's threads with the GIL released, children visited nearest first.

Every rounding that decides a result is the tensor code's (same operations, same order, no fused
multiply-add), and the traversal uses the order-free hit rule of :mod:`torchrt.geometry.traversal`,
so the native and tensor paths return identical ``t``, primitive ids and barycentrics; the tests
in ``tests/geometry/test_native.py`` hold them to that.

Loading: the library that ``make setup`` (``pip install -e .``, see ``setup.py``) built next to
this file; when it is missing or older than the source, a one-time build into
``~/.cache/torchrt/native`` with the system C++ compiler (about 3 s); when neither works, one
warning and ``None`` (callers then use the tensor traversal). ``torch.ops.torchrt.closest_hit``
and ``torch.ops.torchrt.any_hit`` expose the kernel as custom operators for compiled graphs.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.machinery
import os
import shutil
import subprocess
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import torch

from torchrt.geometry.bvh import BVH

__all__ = [
    "NativeAccel",
    "WideBVH",
    "available",
    "build_bvh_native",
    "collapse",
    "library",
    "load_error",
]

_HERE = Path(__file__).resolve().parent
_CSRC = _HERE / "csrc"
_ABI_VERSION = 5
#: Node width of :class:`NativeAccel` (benchmarks/RESULTS.md: BVH8 beat BVH4 on every case).
DEFAULT_WIDTH = 8
#: Trees larger than this (about the L2 cache) interleave 8 rays per thread (benchmarks/RESULTS.md).
INTERLEAVE_ABOVE_BYTES = 4 << 20
#: Wide node sizes in bytes (csrc/rays.cpp ``WideNode``).
_NODE_BYTES = {2: 64, 4: 128, 8: 256}
_P = ctypes.c_void_p
_I64 = ctypes.c_int64
_I32 = ctypes.c_int32


def _flags() -> dict[str, object]:
    scope: dict[str, object] = {}
    exec((_CSRC / "flags.py").read_text(), scope)  # constants only (the file has no imports)
    return scope


def source_hash() -> str:
    """SHA-256 (16 hex digits) of the kernel source and its flags: the identity of a build."""
    flags = _flags()
    h = hashlib.sha256()
    for name in _source_files(flags):
        h.update((_CSRC / name).read_bytes())
    h.update(repr([flags["COMPILE_ARGS"], flags["NATIVE_ARCH_ARGS"], flags["LINK_ARGS"]]).encode())
    return h.hexdigest()[:16]


def _source_files(flags: dict[str, object]) -> list[str]:
    """Sources and headers of the kernel, ``SOURCE`` first (setup.py's ``source_files``)."""
    return [str(flags["SOURCE"]), *flags.get("EXTRA_SOURCES", []), *flags.get("HEADERS", [])]  # type: ignore[misc]


class _State:
    lib: ctypes.CDLL | None = None
    tried = False
    error: str | None = None
    path: Path | None = None


def _declare(lib: ctypes.CDLL) -> ctypes.CDLL:
    lib.trt_version.restype = ctypes.c_int
    lib.trt_source_hash.restype = ctypes.c_char_p
    lib.trt_build_bvh.restype = _I64
    lib.trt_build_bvh.argtypes = [_P, _P, _I64, ctypes.c_int, ctypes.c_int, ctypes.c_float, _P, _P, _P, _P, _P,
                                  ctypes.c_int]  # fmt: skip
    lib.trt_collapse.restype = _I64
    lib.trt_collapse.argtypes = [_P, _P, _P, _I64, ctypes.c_int, _P, _P]
    lib.trt_trace.restype = None
    lib.trt_trace.argtypes = [_P, ctypes.c_int, _I32, _P, _P, _P, _P, ctypes.c_int, ctypes.c_int,
                              _P, _P, _P, _I64, _P, _I64, _I64, ctypes.c_int, ctypes.c_int, ctypes.c_int,
                              _P, _P, _P, _P, ctypes.c_int]  # fmt: skip
    _declare_light_bvh(lib)
    return lib


def _declare_light_bvh(lib: ctypes.CDLL) -> None:
    """The light BVH queries of ``csrc/light_bvh.cpp`` (wrapped by :mod:`torchrt.lights.light_bvh.native`)."""
    f64, c_int = ctypes.c_double, ctypes.c_int
    lib.trt_lbvh_descend.restype = None
    lib.trt_lbvh_descend.argtypes = [_P, _I64, _P, _P, _P, _P, _P, _P, c_int]
    lib.trt_lbvh_pmf.restype = None
    lib.trt_lbvh_pmf.argtypes = [_P, _I64, _P, _P, _P, _P, c_int]
    lib.trt_lbvh_split_cut.restype = None
    lib.trt_lbvh_split_cut.argtypes = [_P, _I64, _P, _P, f64, c_int, _P, c_int]
    lib.trt_lbvh_sample_split.restype = None
    lib.trt_lbvh_sample_split.argtypes = [_P, _I64, _P, _P, _P, _I64, _I64, f64, c_int, _P, _P, c_int]
    lib.trt_lbvh_split_pmf.restype = None
    lib.trt_lbvh_split_pmf.argtypes = [_P, _I64, _P, _P, _P, f64, c_int, _P, c_int]


def _open(path: Path, want_hash: str) -> ctypes.CDLL | str:
    """The library at ``path`` if it loads and matches this source; otherwise why not."""
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        return f"{path}: {exc}"
    try:
        _declare(lib)
    except AttributeError as exc:
        return f"{path}: {exc}"
    if lib.trt_version() != _ABI_VERSION:
        return f"{path}: ABI version {lib.trt_version()}, expected {_ABI_VERSION}"
    got = lib.trt_source_hash().decode()
    if got != want_hash:
        return f"{path}: built from another source ({got}, the source is {want_hash})"
    return lib


def _packaged() -> list[Path]:
    return [_HERE / f"_rays{suffix}" for suffix in importlib.machinery.EXTENSION_SUFFIXES]


def cache_dir() -> Path:
    """Where the run-time fallback build goes: ``$TORCHRT_NATIVE_CACHE`` or ``~/.cache/torchrt/native``."""
    env = os.environ.get("TORCHRT_NATIVE_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "torchrt" / "native"


def compile_library(out: Path, want_hash: str) -> str | None:
    """Compile the kernel to ``out`` with the system C++ compiler; returns an error text or None."""
    cxx = os.environ.get("CXX") or shutil.which("c++") or shutil.which("g++") or shutil.which("clang++")
    if cxx is None:
        return "no C++ compiler found (set CXX, or install g++)"
    flags = _flags()
    src = [str(_CSRC / str(flags["SOURCE"])), *(str(_CSRC / x) for x in flags.get("EXTRA_SOURCES", []))]  # type: ignore[attr-defined]
    base = [cxx, *flags["COMPILE_ARGS"], "-fPIC", "-shared", f'-DTRT_SOURCE_HASH="{want_hash}"']  # type: ignore[misc]
    out.parent.mkdir(parents=True, exist_ok=True)
    errors = []
    for arch in (list(flags["NATIVE_ARCH_ARGS"]), []):  # type: ignore[call-overload]
        with tempfile.NamedTemporaryFile(dir=out.parent, suffix=".so", delete=False) as tmp:
            tmp_path = Path(tmp.name)
        cmd = [*base, *arch, *src, "-o", str(tmp_path), *flags["LINK_ARGS"]]  # type: ignore[misc]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode == 0:
            tmp_path.replace(out)  # atomic: concurrent processes never see a half-written library
            return None
        tmp_path.unlink(missing_ok=True)
        errors.append(proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else f"exit {proc.returncode}")
    return f"{cxx} failed: {'; '.join(errors)}"


def library() -> ctypes.CDLL | None:
    """The loaded kernel, building it once into the cache if needed; None (with one warning) if impossible.

    ``TORCHRT_NATIVE_BUILD=0`` forbids the run-time build (only a packaged library is used).
    """
    if _State.tried:
        return _State.lib
    _State.tried = True
    want = source_hash()
    reasons = []
    for path in [*_packaged(), cache_dir() / f"rays-{want}.so"]:
        if path.exists():
            got = _open(path, want)
            if isinstance(got, ctypes.CDLL):
                _State.lib, _State.path = got, path
                return got
            reasons.append(got)
    if os.environ.get("TORCHRT_NATIVE_BUILD", "1") != "0":
        target = cache_dir() / f"rays-{want}.so"
        err = compile_library(target, want)
        if err is None:
            got = _open(target, want)
            if isinstance(got, ctypes.CDLL):
                _State.lib, _State.path = got, target
                return got
            reasons.append(got)
        else:
            reasons.append(err)
    else:
        reasons.append("TORCHRT_NATIVE_BUILD=0 forbids building it now")
    _State.error = "; ".join(reasons) or "no library found"
    warnings.warn(
        f"torchrt: the native ray kernel is unavailable ({_State.error}); using the tensor traversal. "
        "Run `make setup` to build it.",
        RuntimeWarning,
        stacklevel=2,
    )
    return None


def available() -> bool:
    """Whether the native kernel loads on this machine."""
    return library() is not None


def load_error() -> str | None:
    """Why the kernel did not load (None when it did, or before the first attempt)."""
    return _State.error


def library_path() -> Path | None:
    """The file the kernel was loaded from."""
    return _State.path


def _ptr(t: torch.Tensor) -> int:
    return t.data_ptr()


def _require(lib: ctypes.CDLL | None) -> ctypes.CDLL:
    if lib is None:
        raise RuntimeError(f"the native ray kernel is unavailable: {load_error()}")
    return lib


def build_bvh_native(
    lo: torch.Tensor, hi: torch.Tensor, leaf_size: int, bins: int, traversal_cost: float = 1.0
) -> BVH:
    """:func:`torchrt.geometry.bvh.build_bvh` (``axes="longest"``) in the native kernel: the same tree.

    Args:
        lo: (P,3) float32 CPU primitive box minima.
        hi: (P,3) box maxima.
        leaf_size: largest leaf (1 to 16).
        bins: SAH bins (2 to 256).
        traversal_cost: cost of a traversal step relative to a primitive test.

    Returns:
        The :class:`~torchrt.geometry.bvh.BVH`, tensor for tensor equal to the tensor build's.
    """
    lib = _require(library())
    if not 1 <= leaf_size <= 16:
        raise ValueError(f"leaf_size must be in 1..16, got {leaf_size}")
    if not 2 <= bins <= 256:
        raise ValueError(f"bins must be in 2..256, got {bins}")
    if lo.dtype != torch.float32 or lo.device.type != "cpu" or lo.shape != hi.shape or lo.ndim != 2:
        raise ValueError("build_bvh_native needs (P,3) float32 CPU boxes")
    lo, hi = lo.contiguous(), hi.contiguous()
    p = lo.shape[0]
    if p == 0:
        pad = torch.tensor([[float("inf")] * 3 + [float("-inf")] * 3])
        z = torch.zeros(1, dtype=torch.int64)
        return BVH(torch.cat([pad, pad]), z, z.clone(), torch.zeros(0, dtype=torch.int64), 1, leaf_size)
    max_nodes = 2 * p - 1
    bounds = torch.empty((max_nodes + 1, 6), dtype=torch.float32)
    first = torch.empty(max_nodes, dtype=torch.int64)
    count = torch.empty(max_nodes, dtype=torch.int64)
    order = torch.empty(p, dtype=torch.int64)
    depth = ctypes.c_int64(0)
    m = lib.trt_build_bvh(
        _ptr(lo), _ptr(hi), p, leaf_size, bins, traversal_cost,
        _ptr(bounds), _ptr(first), _ptr(count), _ptr(order), ctypes.addressof(depth), torch.get_num_threads(),
    )  # fmt: skip
    count = count[:m].contiguous()
    return BVH(bounds[: m + 1].contiguous(), first[:m].contiguous(), count, order, int(depth.value), int(count.max()))


@dataclass(frozen=True)
class WideBVH:
    """A BVH collapsed into ``width``-wide nodes, in the kernel's layout.

    Attributes:
        nodes: (num_nodes, bytes) uint8 node records: per child its box (structure of arrays) and
            its code, a node index or a leaf's ``(first slot, count)``.
        width: 4 or 8 children per node.
        root: the root's code (0, or a leaf code when the whole tree is one leaf).
        root_box: (6,) float32 box of the root.
        depth: levels of wide nodes.
    """

    nodes: torch.Tensor
    width: int
    root: int
    root_box: torch.Tensor
    depth: int

    @property
    def num_nodes(self) -> int:
        """Wide nodes."""
        return int(self.nodes.shape[0])

    @property
    def stack_size(self) -> int:
        """Traversal stack entries a ray can need."""
        return self.depth * self.width + 2


def collapse(bvh: BVH, width: int = 8) -> WideBVH:
    """Collapse a binary :class:`~torchrt.geometry.bvh.BVH` into 4- or 8-wide nodes (leaves unchanged).

    Width 2 keeps the binary tree (in the kernel's node layout), for comparison.

    Raises:
        ValueError: for a width other than 4 or 8, or a tree beyond the kernel's leaf encoding
            (more than 2**27 primitive slots).
    """
    lib = _require(library())
    if width not in _NODE_BYTES:
        raise ValueError(f"width must be one of 2, 4, 8; got {width}")
    bounds = bvh.bounds.to(torch.float32).contiguous()
    first, count = bvh.first.contiguous(), bvh.count.contiguous()
    m = bvh.num_nodes
    if bvh.order.numel() == 0:  # an empty scene: nothing to traverse (queries return misses at once)
        return WideBVH(torch.zeros((0, _NODE_BYTES[width]), dtype=torch.uint8), width, 0, bounds[0].clone(), 0)
    depth = ctypes.c_int64(0)
    used = lib.trt_collapse(_ptr(bounds), _ptr(first), _ptr(count), m, width, None, ctypes.addressof(depth))
    if used < 0:
        raise ValueError("the tree has more than 2**27 primitive slots, beyond the native leaf encoding")
    nodes = torch.empty((max(used, 0), _NODE_BYTES[width]), dtype=torch.uint8)
    if used > 0:
        lib.trt_collapse(_ptr(bounds), _ptr(first), _ptr(count), m, width, _ptr(nodes), ctypes.addressof(depth))
    if int(count[0]) > 0:
        root = ~((0 << 4) | (int(count[0]) - 1))
    else:
        root = 0
    return WideBVH(nodes, width, root, bounds[0].clone(), int(depth.value))


def _trace_impl(
    nodes: torch.Tensor, prims: torch.Tensor, kind: torch.Tensor, ids: torch.Tensor, root_box: torch.Tensor,
    origin: torch.Tensor, direction: torch.Tensor, t_min: torch.Tensor, t_max: torch.Tensor,
    width: int, root: int, stack_size: int, has_spheres: bool, interleave: int, near_first: bool, any_hit: bool,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:  # fmt: skip
    lib = _State.lib or _require(library())
    n = origin.shape[0]
    rays = (origin.contiguous(), direction.contiguous(), t_min.contiguous(), t_max.contiguous())
    for x in rays:
        if x.dtype is not torch.float32 or not x.is_cpu:
            raise TypeError(f"native ray queries need float32 CPU tensors, got {x.dtype} on {x.device}")
    shapes_ok = origin.shape == (n, 3) and rays[1].shape == (n, 3)
    shapes_ok = shapes_ok and rays[2].shape in ((n,), (1,)) and rays[3].shape in ((n,), (1,))
    if not shapes_ok:
        raise ValueError(
            "origin and direction must be (N,3), t_min and t_max (N,) or (1,); got "
            f"{[list(x.shape) for x in rays]}"
        )
    # The kernel writes every output lane, so the outputs need no initialisation.
    if any_hit:
        occ = torch.empty(n, dtype=torch.bool)
        t = idx = uv = occ
    else:
        t = torch.empty(n)
        idx = torch.empty(n, dtype=torch.int64)
        uv = torch.empty((n, 2))
        occ = t
    if n and prims.shape[0] == 0:
        if any_hit:
            occ.zero_()
        else:
            t.fill_(float("inf")), idx.fill_(-1), uv.zero_()
    elif n:
        lib.trt_trace(
            nodes.data_ptr(), width, root, root_box.data_ptr(), prims.data_ptr(), kind.data_ptr(), ids.data_ptr(),
            has_spheres, stack_size, rays[0].data_ptr(), rays[1].data_ptr(),
            rays[2].data_ptr(), int(rays[2].shape[0] == n), rays[3].data_ptr(), int(rays[3].shape[0] == n),
            n, any_hit, interleave, near_first, t.data_ptr(), idx.data_ptr(), uv.data_ptr(), occ.data_ptr(),
            torch.get_num_threads(),
        )  # fmt: skip
    return t, idx, uv, occ


_SCENE_ARGS = "Tensor nodes, Tensor prims, Tensor kind, Tensor ids, Tensor root_box"
_RAY_ARGS = "Tensor origin, Tensor direction, Tensor t_min, Tensor t_max"
_TREE_ARGS = "int width, int root, int stack_size, bool has_spheres, int interleave, bool near_first"
_LIBRARY = torch.library.Library("torchrt", "DEF")
_LIBRARY.define(f"closest_hit({_SCENE_ARGS}, {_RAY_ARGS}, {_TREE_ARGS}) -> (Tensor, Tensor, Tensor)")
_LIBRARY.define(f"any_hit({_SCENE_ARGS}, {_RAY_ARGS}, {_TREE_ARGS}) -> Tensor")


def _closest_hit_cpu(*args: object) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    t, idx, uv, _ = _trace_impl(*args, any_hit=False)  # type: ignore[misc, arg-type]
    return t, idx, uv


def _any_hit_cpu(*args: object) -> torch.Tensor:
    return _trace_impl(*args, any_hit=True)[3]  # type: ignore[misc, arg-type]


_LIBRARY.impl("closest_hit", _closest_hit_cpu, "CPU")
_LIBRARY.impl("any_hit", _any_hit_cpu, "CPU")


@torch.library.register_fake("torchrt::closest_hit")
def _closest_hit_fake(nodes, prims, kind, ids, root_box, origin, direction, t_min, t_max, *tree):
    n = origin.shape[0]
    return origin.new_empty(n), origin.new_empty(n, dtype=torch.int64), origin.new_empty((n, 2))


@torch.library.register_fake("torchrt::any_hit")
def _any_hit_fake(nodes, prims, kind, ids, root_box, origin, direction, t_min, t_max, *tree):
    return origin.new_empty(origin.shape[0], dtype=torch.bool)


class NativeAccel:
    """Closest-hit and any-hit queries through the native kernel (``torch.ops.torchrt.*``).

    Args:
        bvh: the binary tree (from either builder).
        prims: (P,9) float32 primitive rows in leaf order (a triangle's vertices, or a sphere's
            centre and radius), as :class:`~torchrt.geometry.traversal.TraversalData` holds them.
        kind: (P,) int64, 0 triangle, 1 sphere, in leaf order.
        prim_id: (P,) int64 scene primitive id of each leaf slot.
        width: node width, 2, 4 or 8 (default :data:`DEFAULT_WIDTH`).
        interleave: rays in flight per thread, 1, 4 or 8 (default: 8 when the tree and primitives
            exceed :data:`INTERLEAVE_ABOVE_BYTES`, where traversal waits on memory, else 1).
        near_first: closest-hit queries visit hit children nearest first (the default), else in
            node order. Neither this nor ``interleave`` nor ``width`` changes a result, only the time.
    """

    def __init__(
        self,
        bvh: BVH,
        prims: torch.Tensor,
        kind: torch.Tensor,
        prim_id: torch.Tensor,
        width: int | None = None,
        interleave: int | None = None,
        near_first: bool = True,
    ) -> None:
        self.wide = collapse(bvh, DEFAULT_WIDTH if width is None else width)
        self.prims = prims.to(torch.float32).contiguous()
        self.kind = kind.to(torch.int64).contiguous()
        self.prim_id = prim_id.to(torch.int64).contiguous()
        self.has_spheres = bool((self.kind == 1).any())
        self.num_prims = int(self.prims.shape[0])
        if interleave is None:
            interleave = 8 if self.nbytes > INTERLEAVE_ABOVE_BYTES else 1
        if interleave not in (1, 4, 8):
            raise ValueError(f"interleave must be one of 1, 4, 8; got {interleave}")
        self.interleave = interleave
        self.near_first = near_first

    @property
    def nbytes(self) -> int:
        """Bytes a traversal reads from: wide nodes and leaf-ordered primitives."""
        return self.wide.nodes.numel() + self.prims.numel() * 4

    @property
    def width(self) -> int:
        """Node width."""
        return self.wide.width

    def _args(self) -> tuple[torch.Tensor, ...]:
        return self.wide.nodes, self.prims, self.kind, self.prim_id, self.wide.root_box

    def _tree(self) -> tuple[int, int, int, bool, int, bool]:
        w = self.wide
        return w.width, w.root, w.stack_size, self.has_spheres, self.interleave, self.near_first

    def closest(
        self, origin: torch.Tensor, direction: torch.Tensor, t_min: torch.Tensor, t_max: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Closest hits: ``(t, prim_id, uv)`` as :func:`torchrt.geometry.traversal.traverse` returns them.

        ``t_min`` and ``t_max`` are (N,) or (1,) (one bound for every ray). Rays with a non-finite
        or zero direction, or a non-finite origin, miss. Under ``torch.compile`` this is the
        operator ``torch.ops.torchrt.closest_hit``; eagerly the same function is called without
        the dispatcher's few microseconds.
        """
        if torch.compiler.is_compiling():
            return torch.ops.torchrt.closest_hit(*self._args(), origin, direction, t_min, t_max, *self._tree())
        t, idx, uv, _ = _trace_impl(*self._args(), origin, direction, t_min, t_max, *self._tree(), any_hit=False)
        return t, idx, uv

    def occluded(
        self, origin: torch.Tensor, direction: torch.Tensor, t_min: torch.Tensor, t_max: torch.Tensor
    ) -> torch.Tensor:
        """(N,) bool: anything hit with ``t`` in ``(t_min, t_max)`` (``torch.ops.torchrt.any_hit``)."""
        if torch.compiler.is_compiling():
            return torch.ops.torchrt.any_hit(*self._args(), origin, direction, t_min, t_max, *self._tree())
        return _trace_impl(*self._args(), origin, direction, t_min, t_max, *self._tree(), any_hit=True)[3]
