"""Native ray queries on the CPU: the compiled kernel behind ``Scene.trace`` and ``Scene.occluded``.

The kernel (``csrc/rays.cpp``, plain C++ with a C ABI, part of the library :mod:`torchrt.native`
loads) does three things over the project's own tensors:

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
in ``tests/geometry/test_native.py`` hold them to that. Every pointer the kernel receives comes
from a tensor whose dtype, device, shape and contiguity were checked here first, and every tree it
collapses passed :func:`check_tree` (child and leaf indices inside the arrays, no cycles), so no
input makes it read outside its buffers; boxes must be finite, as for the tensor builder.

Loading, caching and the CPU checks are :mod:`torchrt.native`'s; ``torch.ops.torchrt.closest_hit``
and ``torch.ops.torchrt.any_hit`` expose the kernel as custom operators for compiled graphs.
"""

from __future__ import annotations

import ctypes
import operator
from dataclasses import dataclass

import torch

from torchrt.geometry.bvh import BVH
from torchrt.native import available as library_available
from torchrt.native import call, function
from torchrt.native import load_error as library_load_error

__all__ = [
    "NativeAccel",
    "TrtAccel",
    "WideBVH",
    "available",
    "build_bvh_native",
    "check_tree",
    "collapse",
    "load_error",
]

#: Node width of :class:`NativeAccel` (benchmarks/RESULTS.md: BVH8 beat BVH4 on every case).
DEFAULT_WIDTH = 8
#: Trees larger than this (about the L2 cache) interleave 8 rays per thread (benchmarks/RESULTS.md).
INTERLEAVE_ABOVE_BYTES = 4 << 20
#: Wide node sizes in bytes (csrc/rays.cpp ``WideNode``).
_NODE_BYTES = {2: 64, 4: 128, 8: 256}
_P = ctypes.c_void_p
_I64 = ctypes.c_int64
_I32 = ctypes.c_int32
_INT = ctypes.c_int


def _fn(name: str) -> object:
    argtypes = {
        "trt_build_bvh": [_P, _P, _I64, _INT, _INT, ctypes.c_float, _P, _P, _P, _P, _P, _P, _INT],
        "trt_collapse": [_P, _P, _P, _I64, _INT, _P, _P, _P],
        "trt_trace": [_P, _INT, _I32, _P, _P, _P, _P, _INT, _INT, _P, _P, _P, _I64, _P, _I64, _I64, _INT, _INT, _INT,
                      _P, _P, _P, _P, _INT],
    }[name]  # fmt: skip
    return function(name, argtypes)


def available() -> bool:
    """Whether the native kernel loads on this machine."""
    return library_available()


def load_error() -> str | None:
    """Why the kernel did not load (None when it did, or before the first attempt)."""
    return library_load_error()


def _ptr(t: torch.Tensor) -> int:
    return t.data_ptr()


#: The builder's limit (``trt_build_bvh``) and the leaf encoding's: a 28-bit first slot, counts 1 to 16.
_MAX_PRIMS = 1 << 40
_MAX_SLOTS = 1 << 27
#: Traversal stack entries the kernel allows (``trt_trace``).
_MAX_STACK = 1 << 20
#: Deepest binary tree :func:`collapse` accepts (it recurses once per wide level; the builders' trees
#: of any realistic scene are far shallower).
_MAX_DEPTH = 1 << 16


def _integer(value: object, name: str) -> int:
    try:
        return operator.index(value)  # type: ignore[arg-type]
    except TypeError:
        raise ValueError(f"{name} must be an integer, got {value!r}") from None


def _want(t: torch.Tensor, name: str, dtype: torch.dtype, shape: tuple[int | None, ...]) -> None:
    """ValueError unless ``t`` is a contiguous CPU tensor of ``dtype`` and ``shape`` (None: any size there)."""
    ok = t.ndim == len(shape) and all(want is None or got == want for got, want in zip(t.shape, shape, strict=True))
    if not ok or t.dtype != dtype or t.device.type != "cpu" or not t.is_contiguous():
        want_s = "x".join("*" if x is None else str(x) for x in shape)
        layout = "contiguous" if t.is_contiguous() else "strided"
        raise ValueError(f"native ray queries: {name} must be a contiguous ({want_s}) {dtype} CPU tensor, got "
                         f"{layout} {list(t.shape)} {t.dtype} on {t.device}")  # fmt: skip


def check_tree(bvh: BVH) -> None:
    """ValueError unless ``bvh``'s arrays form a tree the kernel can collapse and traverse.

    Node ``i`` is a leaf with 1 to 16 slots inside ``order`` (the leaf encoding's 28-bit first slot
    included), or internal with children ``first[i] > i`` and ``first[i] + 1`` among the nodes (so no
    walk can loop); the arrays are CPU tensors of matching sizes. Both builders make such trees; a
    tree edited by hand may not be one, and the kernel would read outside its arrays.
    """
    m = bvh.num_nodes
    for name, t in (("first", bvh.first), ("count", bvh.count), ("order", bvh.order), ("bounds", bvh.bounds)):
        if t.device.type != "cpu":
            raise ValueError(f"collapse: bvh.{name} is on {t.device}; the native kernel needs a CPU tree")
    if bvh.first.dtype != torch.int64 or bvh.count.dtype != torch.int64 or bvh.first.shape != (m,) or \
            bvh.count.shape != (m,):  # fmt: skip
        raise ValueError(f"collapse: first and count must be ({m},) int64, got {bvh.first.dtype} "
                         f"{list(bvh.first.shape)} and {bvh.count.dtype} {list(bvh.count.shape)}")  # fmt: skip
    b = bvh.bounds
    if b.ndim != 2 or b.shape[1] != 6 or b.shape[0] < m or not b.is_floating_point():
        raise ValueError(f"collapse: bounds must be ({m} or more, 6) floats, got {list(bvh.bounds.shape)}")
    if bvh.depth > _MAX_DEPTH:
        raise ValueError(f"collapse: a tree of depth {bvh.depth} is deeper than the native kernel takes ({_MAX_DEPTH})")
    if m == 0:
        raise ValueError("collapse: a tree needs at least its root node")
    first, count = bvh.first, bvh.count
    slots = bvh.order.numel()
    if slots == 0:  # an empty tree: nothing is read
        return
    leaf = count > 0
    idx = torch.arange(m)
    bad_leaf = leaf & ((count > 16) | (first < 0) | (first + count > slots))
    bad_inner = ~leaf & ((count < 0) | (first <= idx) | (first + 1 >= m))
    if bool(bad_leaf.any()) or bool(bad_inner.any()):
        i = int(torch.nonzero(bad_leaf | bad_inner)[0, 0])
        raise ValueError(f"collapse: inconsistent tree at node {i} (first {int(first[i])}, count {int(count[i])}; "
                         f"{m} nodes, {slots} primitive slots)")  # fmt: skip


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
    fn = _fn("trt_build_bvh")
    leaf_size, bins = _integer(leaf_size, "leaf_size"), _integer(bins, "bins")
    if not 1 <= leaf_size <= 16:
        raise ValueError(f"leaf_size must be in 1..16, got {leaf_size}")
    if not 2 <= bins <= 256:
        raise ValueError(f"bins must be in 2..256, got {bins}")
    if (lo.dtype != torch.float32 or hi.dtype != torch.float32 or lo.device.type != "cpu" or hi.device.type != "cpu"
            or lo.shape != hi.shape or lo.ndim != 2 or lo.shape[1] != 3):  # fmt: skip
        raise ValueError(f"build_bvh_native needs (P,3) float32 CPU boxes, got {lo.dtype} {list(lo.shape)} on "
                         f"{lo.device} and {hi.dtype} {list(hi.shape)} on {hi.device}")  # fmt: skip
    if lo.shape[0] > _MAX_PRIMS:
        raise ValueError(f"build_bvh_native: {lo.shape[0]} primitives, the kernel takes at most 2^40")
    if not (bool(torch.isfinite(lo).all()) and bool(torch.isfinite(hi).all())):
        raise ValueError("lo and hi must be finite")  # as build_bvh: a NaN bound hides its whole subtree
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
    depth, nodes = ctypes.c_int64(0), ctypes.c_int64(0)
    call(
        fn, _ptr(lo), _ptr(hi), p, leaf_size, bins, traversal_cost, _ptr(bounds), _ptr(first), _ptr(count),
        _ptr(order), ctypes.addressof(depth), ctypes.addressof(nodes), torch.get_num_threads(),
    )  # fmt: skip
    m = int(nodes.value)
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
        ValueError: for a width other than 2, 4 or 8, a tree that :func:`check_tree` refuses, or a
            tree beyond the kernel's leaf encoding (more than 2**27 primitive slots).
    """
    fn = _fn("trt_collapse")
    if width not in _NODE_BYTES:
        raise ValueError(f"width must be one of 2, 4, 8; got {width}")
    check_tree(bvh)
    bounds = bvh.bounds.to(torch.float32).contiguous()
    first, count = bvh.first.contiguous(), bvh.count.contiguous()
    m = bvh.num_nodes
    if bvh.order.numel() == 0:  # an empty scene: nothing to traverse (queries return misses at once)
        return WideBVH(torch.zeros((0, _NODE_BYTES[width]), dtype=torch.uint8), width, 0, bounds[0].clone(), 0)
    if int(first[count > 0].add(count[count > 0]).max()) > _MAX_SLOTS:
        raise ValueError("the tree has more than 2**27 primitive slots, beyond the native leaf encoding")
    depth, used_c = ctypes.c_int64(0), ctypes.c_int64(0)
    call(fn, _ptr(bounds), _ptr(first), _ptr(count), m, width, None, ctypes.addressof(depth),
                ctypes.addressof(used_c))  # fmt: skip
    used = int(used_c.value)
    if used < 0:
        raise ValueError("the tree has more than 2**27 primitive slots, beyond the native leaf encoding")
    nodes = torch.empty((max(used, 0), _NODE_BYTES[width]), dtype=torch.uint8)
    if used > 0:
        call(fn, _ptr(bounds), _ptr(first), _ptr(count), m, width, _ptr(nodes), ctypes.addressof(depth),
                    ctypes.addressof(used_c))  # fmt: skip
    if int(count[0]) > 0:  # a leaf root: its code (csrc/rays.cpp leaf_code)
        root = ~((int(first[0]) << 4) | (int(count[0]) - 1))
    else:
        root = 0
    return WideBVH(nodes, width, root, bounds[0].clone(), int(depth.value))


def _check_scene(
    nodes: torch.Tensor, prims: torch.Tensor, kind: torch.Tensor, ids: torch.Tensor, root_box: torch.Tensor,
    width: int, root: int, stack_size: int, interleave: int,
) -> None:  # fmt: skip
    """ValueError unless the scene tensors are what the kernel reads.

    The node records themselves are trusted: :func:`collapse` wrote them from a tree that
    :func:`check_tree` accepted (checking them per query would cost a pass over the tree).
    """
    if width not in _NODE_BYTES:
        raise ValueError(f"native ray queries: width must be one of 2, 4, 8; got {width}")
    _want(nodes, "nodes", torch.uint8, (None, _NODE_BYTES[width]))
    _want(prims, "prims", torch.float32, (None, 9))
    p = prims.shape[0]
    _want(kind, "kind", torch.int64, (p,))
    _want(ids, "ids", torch.int64, (p,))
    _want(root_box, "root_box", torch.float32, (6,))
    if not 0 < stack_size < _MAX_STACK:
        raise ValueError(f"native ray queries: stack size {stack_size} out of range (a tree too deep?)")
    if interleave not in (1, 4, 8):
        raise ValueError(f"native ray queries: interleave must be one of 1, 4, 8; got {interleave}")
    if root >= 0 and p and root >= nodes.shape[0]:
        raise ValueError(f"native ray queries: root node {root} of {nodes.shape[0]}")
    if root < 0 and ((~root & 0xFFFFFFFF) >> 4) + (~root & 15) + 1 > p:
        raise ValueError(f"native ray queries: the root leaf's slots lie outside the {p} primitives")


def _trace_impl(
    nodes: torch.Tensor, prims: torch.Tensor, kind: torch.Tensor, ids: torch.Tensor, root_box: torch.Tensor,
    origin: torch.Tensor, direction: torch.Tensor, t_min: torch.Tensor, t_max: torch.Tensor,
    width: int, root: int, stack_size: int, has_spheres: bool, interleave: int, near_first: bool, any_hit: bool,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:  # fmt: skip
    fn = _fn("trt_trace")
    for x in (origin, direction, t_min, t_max):
        if x.dtype is not torch.float32 or not x.is_cpu:
            raise TypeError(f"native ray queries need float32 CPU tensors, got {x.dtype} on {x.device}")
    n = origin.shape[0] if origin.ndim else -1
    shapes_ok = origin.shape == (n, 3) and direction.shape == (n, 3)
    shapes_ok = shapes_ok and t_min.shape in ((n,), (1,)) and t_max.shape in ((n,), (1,))
    if not shapes_ok:
        raise ValueError(
            "origin and direction must be (N,3), t_min and t_max (N,) or (1,); got "
            f"{[list(x.shape) for x in (origin, direction, t_min, t_max)]}"
        )
    _check_scene(nodes, prims, kind, ids, root_box, width, root, stack_size, interleave)
    rays = (origin.contiguous(), direction.contiguous(), t_min.contiguous(), t_max.contiguous())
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
        call(
            fn, nodes.data_ptr(), width, root, root_box.data_ptr(), prims.data_ptr(), kind.data_ptr(), ids.data_ptr(),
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


class TrtAccel(ctypes.Structure):
    """``TrtAccel`` of ``csrc/rays.h``: a :class:`NativeAccel`'s arrays, for kernels that trace rays themselves."""

    _fields_ = [
        ("nodes", ctypes.c_void_p), ("root_box", ctypes.c_void_p), ("prims", ctypes.c_void_p),
        ("kind", ctypes.c_void_p), ("ids", ctypes.c_void_p), ("width", ctypes.c_int32), ("root", ctypes.c_int32),
        ("has_spheres", ctypes.c_int32), ("stack_size", ctypes.c_int32), ("interleave", ctypes.c_int32),
        ("near_first", ctypes.c_int32), ("num_prims", ctypes.c_int64),
    ]  # fmt: skip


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
        slots = bvh.order.numel()
        for name, t, shape in (("prims", prims, (slots, 9)), ("kind", kind, (slots,)), ("prim_id", prim_id, (slots,))):
            if tuple(t.shape) != shape or t.device.type != "cpu":
                raise ValueError(f"NativeAccel: {name} must be a CPU tensor of shape {list(shape)} (one row per "
                                 f"leaf slot of the tree), got {list(t.shape)} on {t.device}")  # fmt: skip
        self.wide = collapse(bvh, DEFAULT_WIDTH if width is None else width)
        if self.wide.stack_size >= _MAX_STACK:
            raise ValueError(f"NativeAccel: a tree of {self.wide.depth} wide levels is too deep for the kernel's stack")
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

    def record(self) -> TrtAccel:
        """The :class:`TrtAccel` of this accelerator (pointers into its tensors, which it keeps alive)."""
        w = self.wide
        return TrtAccel(
            w.nodes.data_ptr(), w.root_box.data_ptr(), self.prims.data_ptr(), self.kind.data_ptr(),
            self.prim_id.data_ptr(), w.width, w.root, int(self.has_spheres), w.stack_size, self.interleave,
            int(self.near_first), self.num_prims,
        )  # fmt: skip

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
