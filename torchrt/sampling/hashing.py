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

__all__ = ["hash_uniform", "pcg_hash"]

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


def hash_uniform(pixel: torch.Tensor, sample: torch.Tensor | int, dim: int, seed: int = 0) -> torch.Tensor:
    """Uniform float32 in ``[0, 1)`` for each (pixel, sample, dimension, seed).

    Args:
        pixel: (N,) int64 pixel (lane) indices.
        sample: (N,) int64 or scalar sample index.
        dim: sample dimension.
        seed: render seed.

    Returns:
        (N,) float32 in ``[0, 1)`` (24 random bits, never 1.0).

    Example:
        >>> u = hash_uniform(torch.arange(4), 0, 0)
        >>> bool(((u >= 0) & (u < 1)).all())
        True
    """
    # int64 throughout: a narrower pixel tensor would otherwise win type promotion over the 0-dim
    # int64 state and the 32-bit arithmetic below would overflow.
    pixel = torch.as_tensor(pixel).to(torch.int64)
    h = pcg_hash((torch.as_tensor(seed, dtype=torch.int64) * 0x9E3779B9 + dim) & _MASK)
    h = pcg_hash((h ^ (torch.as_tensor(sample, dtype=torch.int64) & _MASK)) & _MASK)
    h = pcg_hash((h ^ (pixel & _MASK)) ^ ((pixel >> 32) & _MASK))
    return (h >> 8).to(torch.float32) * (1.0 / (1 << 24))
