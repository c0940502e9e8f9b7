"""Counter-based random numbers: a pure function of (pixel, sample index, dimension, seed).

Library code never touches the global torch RNG (docs/architecture.md, randomness). Each value is a hash
of its coordinates, so renders are reproducible bit for bit, independent of batch size and
lane order, and progressive. 32-bit arithmetic is done in int64 and masked (torch's uint32
coverage is thin).

References:
    M. Jarzynski, M. Olano, "Hash Functions for GPU Rendering", JCGT 9(3), 2020 (PCG hash).
"""

from __future__ import annotations

import torch

__all__ = ["hash_uniform", "pcg_hash", "pcg_hash_i32", "pcg_hash_int", "signed32"]

_MASK = 0xFFFFFFFF


def pcg_hash(x: torch.Tensor) -> torch.Tensor:
    """PCG-RXS-M-XS 32-bit hash of int64 tensors holding 32-bit values (Jarzynski and Olano 2020).

    Example:
        >>> int(pcg_hash(torch.tensor([0]))[0]) == int(pcg_hash(torch.tensor([0]))[0])
        True
    """
    state = (x * 747796405 + 2891336453) & _MASK
    shift = ((state >> 28) + 4) & _MASK
    word = (((state >> shift) ^ state) * 277803737) & _MASK
    return ((word >> 22) ^ word) & _MASK


def pcg_hash_int(x: int) -> int:
    """:func:`pcg_hash` of one Python integer (the same bits, without a tensor).

    Example:
        >>> pcg_hash_int(7) == int(pcg_hash(torch.tensor([7]))[0])
        True
    """
    state = (x * 747796405 + 2891336453) & _MASK
    word = (((state >> ((state >> 28) + 4)) ^ state) * 277803737) & _MASK
    return ((word >> 22) ^ word) & _MASK


def hash_uniform(
    pixel: torch.Tensor, sample: torch.Tensor | int, dim: int | list[int], seed: int = 0
) -> torch.Tensor:
    """Uniform float32 in ``[0, 1)`` for each (pixel, sample, dimension, seed).

    Args:
        pixel: (N,) int64 pixel (lane) indices.
        sample: (N,) int64 or scalar sample index.
        dim: sample dimension, or a list of D dimensions (one hash chain for all of them).
        seed: render seed.

    Returns:
        (N,) float32 in ``[0, 1)`` (24 random bits, never 1.0), or (N,D) for a list of dimensions.

    Example:
        >>> u = hash_uniform(torch.arange(4), 0, 0)
        >>> bool(((u >= 0) & (u < 1)).all())
        True
    """
    # int64 throughout: a narrower pixel tensor would otherwise win type promotion over the 0-dim
    # int64 state and the 32-bit arithmetic below would overflow.
    pixel = torch.as_tensor(pixel).to(torch.int64)
    dims = [dim] if isinstance(dim, int) else list(dim)
    first = [signed32(pcg_hash_int((seed * 0x9E3779B9 + d) & _MASK)) for d in dims]
    sample = torch.as_tensor(sample, dtype=torch.int64, device=pixel.device)
    # The same bits as pcg_hash, computed in wrapping int32 arithmetic (half the memory traffic).
    word = ((pixel & _MASK) ^ ((pixel >> 32) & _MASK)).to(torch.int32)[..., None]
    sample = sample.to(torch.int32)
    if sample.dim():
        sample = sample[..., None]
    h = pcg_hash_i32(torch.tensor(first, dtype=torch.int32, device=pixel.device) ^ sample)
    h = pcg_hash_i32(h ^ word)
    out = ((h >> 8) & 0xFFFFFF).to(torch.float32) * (1.0 / (1 << 24))
    return out[..., 0] if isinstance(dim, int) else out


def signed32(x: int) -> int:
    """A uint32 value as the int32 with the same bits (for wrapping int32 arithmetic)."""
    x &= _MASK
    return x - (1 << 32) if x >= 1 << 31 else x


_A32, _B32, _C32 = signed32(747796405), signed32(2891336453), signed32(277803737)


def pcg_hash_i32(x: torch.Tensor) -> torch.Tensor:
    """:func:`pcg_hash` on int32 tensors holding uint32 bits (wrapping multiply, masked right shifts)."""
    state = x * _A32 + _B32
    shift = ((state >> 28) & 15) + 4
    word = (((state >> shift) & ((1 << (32 - shift)) - 1)) ^ state) * _C32
    return ((word >> 22) & 1023) ^ word
