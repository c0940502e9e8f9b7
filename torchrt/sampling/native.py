"""The samplers in the native library: :meth:`Sampler.get_pairs` lane by lane, the same bits.

:func:`pack` turns a :class:`~torchrt.sampling.samplers.Sampler` into the record the native path
tracer and :func:`get_pairs` read (``csrc/samplers.h``); the C++ is integer arithmetic that mirrors
:mod:`torchrt.sampling.hashing`, :mod:`~torchrt.sampling.lowdiscrepancy` and
:mod:`~torchrt.sampling.samplers` operation for operation, so every sampler's values are equal bit
for bit (``tests/sampling/test_native_samplers.py``).
"""

from __future__ import annotations

import ctypes
import math

import torch

from torchrt.native import call, function
from torchrt.sampling.samplers import SAMPLER_TYPES, Sampler

__all__ = ["TrtSampler", "get_pairs", "pack", "sampler_record", "sampler_tensor"]

_MASK = 0xFFFFFFFF


class TrtSampler(ctypes.Structure):
    """``TrtSampler`` of ``csrc/samplers.h``."""

    _fields_ = [
        ("kind", ctypes.c_int32), ("seed", ctypes.c_uint32), ("seed64", ctypes.c_int64), ("spp", ctypes.c_int32),
        ("width", ctypes.c_int32), ("height", ctypes.c_int32), ("strat_nx", ctypes.c_int32),
        ("strat_ny", ctypes.c_int32), ("zs_log2_spp", ctypes.c_int32), ("zs_digits", ctypes.c_int32),
    ]  # fmt: skip


def pack(sampler: Sampler) -> TrtSampler:
    """The native record of ``sampler`` (its kind, seed, and the constants its tensor code derives)."""
    nx = math.isqrt(sampler.spp)
    while sampler.spp % nx:
        nx -= 1
    log2_spp = max(sampler.spp - 1, 0).bit_length()
    log2_res = max(max(sampler.width, sampler.height) - 1, 0).bit_length()
    seed64 = ((sampler.seed + (1 << 63)) % (1 << 64)) - (1 << 63)  # the int64 the zsobol salt XORs in
    return TrtSampler(
        SAMPLER_TYPES.index(sampler.name), sampler.seed & _MASK, seed64, sampler.spp, sampler.width, sampler.height,
        nx, sampler.spp // nx, log2_spp, log2_res + (log2_spp + 1) // 2,
    )  # fmt: skip


def sampler_tensor(sampler: Sampler) -> torch.Tensor:
    """:func:`pack`'s record as a (10,) int64 tensor, the form the ``torchrt::`` ops take it in."""
    rec = pack(sampler)
    return torch.tensor([getattr(rec, name) for name, _ in TrtSampler._fields_], dtype=torch.int64)


def sampler_record(values: torch.Tensor) -> TrtSampler:
    """The record of a :func:`sampler_tensor` tensor.

    Raises:
        ValueError: not a (10,) int64 tensor.
    """
    if values.shape != (len(TrtSampler._fields_),) or values.dtype != torch.int64:
        raise ValueError(f"a sampler record is a ({len(TrtSampler._fields_)},) int64 tensor, got {tuple(values.shape)} "
                         f"{values.dtype}")  # fmt: skip
    return TrtSampler(*values.tolist())


def get_pairs(sampler: Sampler, pixel: torch.Tensor, index: torch.Tensor | int, dim: int, count: int) -> torch.Tensor:
    """:meth:`Sampler.get_pairs` in the native library: (N, 2 count) float32, the same values.

    Raises:
        ValueError: ``pixel`` not (N,) on the CPU, an ``index`` of another shape, or ``dim``/``count`` out of range.
    """
    if pixel.ndim != 1 or pixel.device.type != "cpu":
        raise ValueError(f"native samplers need (N,) CPU pixel indices, got {tuple(pixel.shape)} on {pixel.device}")
    if not (0 <= dim and 1 <= count <= 64):
        raise ValueError(f"native samplers: dim must be >= 0 and count in 1..64, got {dim}, {count}")
    n = pixel.shape[0]
    idx = torch.as_tensor(index, dtype=torch.int64).expand(n).contiguous()
    pix = pixel.to(torch.int64).contiguous()
    out = torch.empty(n, 2 * count, dtype=torch.float32)
    fn = function("trt_sampler_pairs", [ctypes.c_void_p, ctypes.c_int64, ctypes.c_void_p, ctypes.c_void_p,
                                        ctypes.c_int, ctypes.c_int, ctypes.c_void_p, ctypes.c_int])  # fmt: skip
    rec = pack(sampler)
    if n:
        call(fn, ctypes.byref(rec), n, pix.data_ptr(), idx.data_ptr(), dim, count, out.data_ptr(),
             torch.get_num_threads())  # fmt: skip
    return out
