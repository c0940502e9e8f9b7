"""The light BVH's queries in the native kernel on the CPU: descent, pmf, and adaptive splitting.

The level-by-level tensor code of :mod:`.tree` and :mod:`.split` launches a few dozen small
float64 operations per tree level; on the CPU the same computations run here lane by lane in
``torchrt/lights/csrc/light_bvh.cpp`` (part of the library that :mod:`torchrt.native`
loads), on torch's threads. The tensor code stays the reference and the path on other devices;
``tests/lights/test_light_bvh_native.py`` holds the two together (same lights, pmfs within
float64 rounding).

:func:`usable` decides per call: CPU float64 tensors, the library loaded, and
``TORCHRT_LIGHT_BVH_NATIVE`` not ``0``.
"""

from __future__ import annotations

import ctypes
import os
from typing import Protocol

import torch

from torchrt.native import call, function, library

__all__ = [
    "MAX_SLOTS", "descend", "leaf_pmf", "sample_split_tree", "split_cut", "split_pmf_tree", "tree_record", "usable",
]  # fmt: skip

F64 = torch.float64


class LightBVH(Protocol):
    """What the kernel reads of a :class:`torchrt.lights.light_bvh.tree.LightBVH` (which calls this module).

    A structural type, so that this module needs no import of the tree.
    """

    feat: torch.Tensor
    child: torch.Tensor
    parent: torch.Tensor
    power_mean: torch.Tensor
    power_var: torch.Tensor
    scale: float
    power_scale: float

    @property
    def num_nodes(self) -> int:
        """Number of tree nodes."""
        ...


class _Tree(ctypes.Structure):
    """``TrtLightTree`` of ``csrc/light_bvh.cpp``: pointers into the LightBVH's tensors."""

    _fields_ = [
        ("feat", ctypes.c_void_p), ("child", ctypes.c_void_p), ("parent", ctypes.c_void_p),
        ("power_mean", ctypes.c_void_p), ("power_var", ctypes.c_void_p), ("num_nodes", ctypes.c_int64),
        ("scale", ctypes.c_double), ("power_scale", ctypes.c_double),
    ]  # fmt: skip


def usable(*tensors: torch.Tensor, slots: int = 1) -> bool:
    """Whether the native queries apply to these tensors (all on the CPU) and a cut of ``slots`` on this machine."""
    if os.environ.get("TORCHRT_LIGHT_BVH_NATIVE", "1") == "0" or not 1 <= slots <= MAX_SLOTS:
        return False
    if any(t.device.type != "cpu" for t in tensors):
        return False
    return library() is not None


def _c(t: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    return t.to(dtype).contiguous()


def tree_record(bvh: LightBVH) -> tuple[_Tree, list[torch.Tensor]]:
    """The tree record and the tensors it points into (kept alive by the caller for the call)."""
    keep = [_c(bvh.feat, F64), _c(bvh.child, torch.int64), _c(bvh.parent, torch.int64), _c(bvh.power_mean, F64),
            _c(bvh.power_var, F64)]  # fmt: skip
    rec = _Tree(*(k.data_ptr() for k in keep), bvh.num_nodes, float(bvh.scale), float(bvh.power_scale))
    return rec, keep


_P, _I64, _INT, _F64 = ctypes.c_void_p, ctypes.c_int64, ctypes.c_int, ctypes.c_double
_ARGTYPES = {
    "trt_lbvh_descend": [_P, _I64, _P, _P, _P, _P, _P, _P, _INT],
    "trt_lbvh_pmf": [_P, _I64, _P, _P, _P, _P, _INT],
    "trt_lbvh_split_cut": [_P, _I64, _P, _P, _F64, _INT, _P, _INT],
    "trt_lbvh_sample_split": [_P, _I64, _P, _P, _P, _I64, _I64, _F64, _INT, _P, _P, _INT],
    "trt_lbvh_split_pmf": [_P, _I64, _P, _P, _P, _F64, _INT, _P, _INT],
}


def _call(name: str, *args: object) -> None:
    call(function(name, _ARGTYPES[name]), *args)


def _points(p: torch.Tensor, n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, int]:
    """``p`` and ``n`` as contiguous (N,3) float64 CPU tensors (ValueError otherwise)."""
    if p.ndim != 2 or p.shape[1] != 3 or n.shape != p.shape:
        raise ValueError(f"light BVH queries need (N,3) points and normals, got {tuple(p.shape)} and {tuple(n.shape)}")
    return _c(p, F64), _c(n, F64), int(p.shape[0])


def _nodes(node: torch.Tensor, bvh: LightBVH, num: int, what: str) -> torch.Tensor:
    """``node`` as (N,) int64 node indices of ``bvh`` (ValueError for another shape or an index out of range)."""
    if node.shape != (num,):
        raise ValueError(f"light BVH {what}: want ({num},) node indices, got {tuple(node.shape)}")
    node = _c(node, torch.int64)
    if num and (int(node.min()) < 0 or int(node.max()) >= bvh.num_nodes):
        raise ValueError(f"light BVH {what}: node index out of range 0..{bvh.num_nodes - 1}")
    return node


#: Most slots of a split cut the kernel holds (``trt_lbvh_split_cut``); wider cuts take the tensor code.
MAX_SLOTS = 64


def _slots(m: int) -> int:
    if not 1 <= int(m) <= MAX_SLOTS:
        raise ValueError(f"light BVH splitting: m must be in 1..{MAX_SLOTS}, got {m}")
    return int(m)


def descend(
    bvh: LightBVH, start: torch.Tensor | None, p: torch.Tensor, n: torch.Tensor, u: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """One stochastic descent per lane from ``start`` (N,) nodes (None: the root): ``(leaf, pmf)``."""
    rec, keep = tree_record(bvh)
    p, n, num = _points(p, n)
    if u.shape != (num,):
        raise ValueError(f"light BVH descent: want ({num},) uniforms, got {tuple(u.shape)}")
    u = _c(u, F64)
    st = _nodes(start, bvh, num, "descent") if start is not None else None
    leaf = torch.empty(num, dtype=torch.int64)
    prob = torch.empty(num, dtype=F64)
    start_ptr = st.data_ptr() if st is not None else None
    if num and bvh.num_nodes:
        _call("trt_lbvh_descend", ctypes.byref(rec), num, start_ptr, p.data_ptr(), n.data_ptr(), u.data_ptr(),
              leaf.data_ptr(), prob.data_ptr(), torch.get_num_threads())  # fmt: skip
    else:
        leaf.fill_(-1), prob.zero_()
    del keep
    return leaf, prob


def leaf_pmf(bvh: LightBVH, node: torch.Tensor, p: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
    """Probability (N,) of a descent from the root reaching leaf ``node`` (N,) (the tree part of the pmf)."""
    rec, keep = tree_record(bvh)
    p, n, num = _points(p, n)
    node = _nodes(node, bvh, num, "pmf")
    prob = torch.empty(num, dtype=F64)
    if num:
        _call("trt_lbvh_pmf", ctypes.byref(rec), num, node.data_ptr(), p.data_ptr(), n.data_ptr(), prob.data_ptr(),
              torch.get_num_threads())  # fmt: skip
    del keep
    return prob


def split_cut(bvh: LightBVH, p: torch.Tensor, n: torch.Tensor, threshold: float, m: int) -> torch.Tensor:
    """The split cut (N, m) int64 at every lane (:func:`~torchrt.lights.light_bvh.split.split_cut`)."""
    rec, keep = tree_record(bvh)
    p, n, num = _points(p, n)
    m = _slots(m)
    slots = torch.empty(num, m, dtype=torch.int64)
    if num:
        _call("trt_lbvh_split_cut", ctypes.byref(rec), num, p.data_ptr(), n.data_ptr(), float(threshold), m,
              slots.data_ptr(), torch.get_num_threads())  # fmt: skip
    del keep
    return slots


def sample_split_tree(
    bvh: LightBVH, p: torch.Tensor, n: torch.Tensor, u: torch.Tensor, offset: int, threshold: float, m: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Leaves and pmfs (N, m) below the ``m`` slots of the cut, slot ``j`` descending with ``u[:, offset + j]``."""
    rec, keep = tree_record(bvh)
    p, n, num = _points(p, n)
    m = _slots(m)
    if u.ndim != 2 or u.shape[0] != num or not 0 <= offset <= u.shape[1] - m:
        raise ValueError(f"light BVH splitting: want ({num}, >= offset + m) uniforms, got {tuple(u.shape)}, "
                         f"offset {offset}, m {m}")  # fmt: skip
    u = _c(u, F64)
    leaf = torch.empty(num, m, dtype=torch.int64)
    prob = torch.empty(num, m, dtype=F64)
    if num:
        _call("trt_lbvh_sample_split", ctypes.byref(rec), num, p.data_ptr(), n.data_ptr(), u.data_ptr(), u.shape[1],
              offset, float(threshold), m, leaf.data_ptr(), prob.data_ptr(), torch.get_num_threads())  # fmt: skip
    del keep
    return leaf, prob


def split_pmf_tree(
    bvh: LightBVH, node: torch.Tensor, p: torch.Tensor, n: torch.Tensor, threshold: float, m: int
) -> torch.Tensor:
    """Probability (N,) of leaf ``node`` within its slot of the ``m``-slot cut at each lane (0 outside the cut)."""
    rec, keep = tree_record(bvh)
    p, n, num = _points(p, n)
    node = _nodes(node, bvh, num, "split pmf")
    m = _slots(m)
    prob = torch.empty(num, dtype=F64)
    if num:
        _call("trt_lbvh_split_pmf", ctypes.byref(rec), num, node.data_ptr(), p.data_ptr(), n.data_ptr(),
              float(threshold), m, prob.data_ptr(), torch.get_num_threads())  # fmt: skip
    del keep
    return prob
