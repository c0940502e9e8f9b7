"""The light BVH's queries in the native kernel on the CPU: descent, pmf, and adaptive splitting.

The level-by-level tensor code of :mod:`.tree` and :mod:`.split` launches a few dozen small
float64 operations per tree level; on the CPU the same computations run here lane by lane in
``torchrt/geometry/csrc/light_bvh.cpp`` (part of the library that :mod:`torchrt.geometry.native`
loads), on torch's threads. The tensor code stays the reference and the path on other devices;
``tests/lights/test_light_bvh_native.py`` holds the two together (same lights, pmfs within
float64 rounding).

:func:`usable` decides per call: CPU float64 tensors, the library loaded, and
``TORCHRT_LIGHT_BVH_NATIVE`` not ``0``.
"""

from __future__ import annotations

import ctypes
import os
from typing import TYPE_CHECKING

import torch

from torchrt.geometry import native as _kernel

if TYPE_CHECKING:
    from torchrt.lights.light_bvh.tree import LightBVH

__all__ = ["descend", "leaf_pmf", "sample_split_tree", "split_cut", "split_pmf_tree", "usable"]

F64 = torch.float64


class _Tree(ctypes.Structure):
    """``TrtLightTree`` of ``csrc/light_bvh.cpp``: pointers into the LightBVH's tensors."""

    _fields_ = [
        ("feat", ctypes.c_void_p), ("child", ctypes.c_void_p), ("parent", ctypes.c_void_p),
        ("power_mean", ctypes.c_void_p), ("power_var", ctypes.c_void_p), ("num_nodes", ctypes.c_int64),
        ("scale", ctypes.c_double), ("power_scale", ctypes.c_double),
    ]  # fmt: skip


def usable(*tensors: torch.Tensor) -> bool:
    """Whether the native queries apply to these tensors (all on the CPU) on this machine."""
    if os.environ.get("TORCHRT_LIGHT_BVH_NATIVE", "1") == "0":
        return False
    if any(t.device.type != "cpu" for t in tensors):
        return False
    return _kernel.library() is not None


def _c(t: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    return t.to(dtype).contiguous()


def _tree(bvh: LightBVH) -> tuple[_Tree, list[torch.Tensor]]:
    """The tree record and the tensors it points into (kept alive by the caller for the call)."""
    keep = [_c(bvh.feat, F64), _c(bvh.child, torch.int64), _c(bvh.parent, torch.int64), _c(bvh.power_mean, F64),
            _c(bvh.power_var, F64)]  # fmt: skip
    rec = _Tree(*(k.data_ptr() for k in keep), bvh.num_nodes, float(bvh.scale), float(bvh.power_scale))
    return rec, keep


def _lib() -> ctypes.CDLL:
    lib = _kernel.library()
    if lib is None:
        raise RuntimeError("the native light BVH queries need the native kernel (see torchrt.geometry.native)")
    return lib


def descend(
    bvh: LightBVH, start: torch.Tensor | None, p: torch.Tensor, n: torch.Tensor, u: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """One stochastic descent per lane from ``start`` (N,) nodes (None: the root): ``(leaf, pmf)``."""
    rec, keep = _tree(bvh)
    num = p.shape[0]
    p, n, u = _c(p, F64), _c(n, F64), _c(u, F64)
    st = _c(start, torch.int64) if start is not None else None
    leaf = torch.empty(num, dtype=torch.int64)
    prob = torch.empty(num, dtype=F64)
    start_ptr = st.data_ptr() if st is not None else None
    _lib().trt_lbvh_descend(ctypes.byref(rec), num, start_ptr, p.data_ptr(), n.data_ptr(), u.data_ptr(),
                            leaf.data_ptr(), prob.data_ptr(), torch.get_num_threads())  # fmt: skip
    del keep
    return leaf, prob


def leaf_pmf(bvh: LightBVH, node: torch.Tensor, p: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
    """Probability (N,) of a descent from the root reaching leaf ``node`` (N,) (the tree part of the pmf)."""
    rec, keep = _tree(bvh)
    num = p.shape[0]
    node, p, n = _c(node, torch.int64), _c(p, F64), _c(n, F64)
    prob = torch.empty(num, dtype=F64)
    _lib().trt_lbvh_pmf(ctypes.byref(rec), num, node.data_ptr(), p.data_ptr(), n.data_ptr(), prob.data_ptr(),
                        torch.get_num_threads())  # fmt: skip
    del keep
    return prob


def split_cut(bvh: LightBVH, p: torch.Tensor, n: torch.Tensor, threshold: float, m: int) -> torch.Tensor:
    """The split cut (N, m) int64 at every lane (:func:`~torchrt.lights.light_bvh.split.split_cut`)."""
    rec, keep = _tree(bvh)
    num = p.shape[0]
    p, n = _c(p, F64), _c(n, F64)
    slots = torch.empty(num, m, dtype=torch.int64)
    _lib().trt_lbvh_split_cut(ctypes.byref(rec), num, p.data_ptr(), n.data_ptr(), float(threshold), m,
                              slots.data_ptr(), torch.get_num_threads())  # fmt: skip
    del keep
    return slots


def sample_split_tree(
    bvh: LightBVH, p: torch.Tensor, n: torch.Tensor, u: torch.Tensor, offset: int, threshold: float, m: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Leaves and pmfs (N, m) below the ``m`` slots of the cut, slot ``j`` descending with ``u[:, offset + j]``."""
    rec, keep = _tree(bvh)
    num = p.shape[0]
    p, n, u = _c(p, F64), _c(n, F64), _c(u, F64)
    leaf = torch.empty(num, m, dtype=torch.int64)
    prob = torch.empty(num, m, dtype=F64)
    _lib().trt_lbvh_sample_split(ctypes.byref(rec), num, p.data_ptr(), n.data_ptr(), u.data_ptr(), u.shape[1],
                                 offset, float(threshold), m, leaf.data_ptr(), prob.data_ptr(),
                                 torch.get_num_threads())  # fmt: skip
    del keep
    return leaf, prob


def split_pmf_tree(
    bvh: LightBVH, node: torch.Tensor, p: torch.Tensor, n: torch.Tensor, threshold: float, m: int
) -> torch.Tensor:
    """Probability (N,) of leaf ``node`` within its slot of the ``m``-slot cut at each lane (0 outside the cut)."""
    rec, keep = _tree(bvh)
    num = p.shape[0]
    node, p, n = _c(node, torch.int64), _c(p, F64), _c(n, F64)
    prob = torch.empty(num, dtype=F64)
    _lib().trt_lbvh_split_pmf(ctypes.byref(rec), num, node.data_ptr(), p.data_ptr(), n.data_ptr(), float(threshold),
                              m, prob.data_ptr(), torch.get_num_threads())  # fmt: skip
    del keep
    return prob
