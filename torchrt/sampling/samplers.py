"""Samplers: deterministic, stateless maps (pixel, sample index, dimension, seed) -> [0,1)^2.

Every sampler is progressive (sample ``i`` of a pixel does not depend on how many samples are
drawn) and reproducible in any batch order. Dimensions come in pairs: ``get_2d(pixel, index, dim)``
returns dimensions ``dim`` and ``dim + 1``; a render gives each bounce a fixed budget of
dimensions (``BOUNCE_DIMENSIONS``) starting at ``CAMERA_DIMENSIONS + depth * BOUNCE_DIMENSIONS``.

* ``independent``: a counter-based hash of all four coordinates.
* ``stratified``: jittered strata of an ``nx x ny`` grid (``nx * ny = spp``), visited in a
  per-(pixel, dimension) random order, so a full pixel is stratified in every dimension pair.
* ``halton``: bases 2 and 3 for each pair, Owen-scrambled (hash-based nested digit
  permutations) per (pixel, pair).
* ``sobol``: the first two Sobol dimensions for each pair, with the sample index shuffled by
  nested uniform scrambling and each dimension Owen-scrambled, seeded per (pixel, pair)
  (Burley 2020): every aligned block of 2^k samples of a pixel is a (0,k,2)-net.

References:
    pbrt-v4 ``src/pbrt/samplers.h`` (``IndependentSampler``, ``StratifiedSampler``,
    ``HaltonSampler``, ``PaddedSobolSampler``); B. Burley, JCGT 9(4), 2020.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import torch

from torchrt.sampling.hashing import hash_uniform, pcg_hash
from torchrt.sampling.lowdiscrepancy import (
    owen_scramble,
    permutation_element,
    scrambled_radical_inverse,
    sobol_2d,
    to_unit_float,
)

__all__ = ["BOUNCE_DIMENSIONS", "CAMERA_DIMENSIONS", "SAMPLER_TYPES", "Sampler", "make_sampler"]

#: Dimensions of the camera sample (pixel jitter, lens) and of every bounce.
CAMERA_DIMENSIONS = 4
BOUNCE_DIMENSIONS = 8
SAMPLER_TYPES = ("independent", "stratified", "halton", "sobol")
_MASK = 0xFFFFFFFF


def _seed(pixel: torch.Tensor, dim: int, seed: int, salt: int) -> torch.Tensor:
    """A 32-bit hash of (pixel, dimension, seed, salt): the scrambling seed of one dimension pair."""
    h = pcg_hash(torch.tensor((seed * 0x9E3779B9 + dim * 0x85EBCA6B + salt) & _MASK, dtype=torch.int64))
    return pcg_hash((pcg_hash(pixel & _MASK) ^ h ^ ((pixel >> 32) & _MASK)) & _MASK)


@dataclass(frozen=True)
class Sampler:
    """A sampler by name; ``get_2d`` and ``get_1d`` are pure functions of their arguments.

    Args:
        name: one of :data:`SAMPLER_TYPES`.
        spp: samples per pixel the render will take (``stratified`` needs it; others use it only
            to warn: ``sobol`` keeps its net property for powers of two).
        seed: render seed.
    """

    name: str
    spp: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        if self.name not in SAMPLER_TYPES:
            raise ValueError(f"unknown sampler {self.name!r}; available: {', '.join(SAMPLER_TYPES)}")
        if self.spp < 1:
            raise ValueError(f"spp must be >= 1, got {self.spp}")
        if self.name == "sobol" and self.spp & (self.spp - 1):
            warnings.warn(
                f"sobol sampler: spp {self.spp} is not a power of two; the net property is lost", stacklevel=3
            )

    def get_2d(self, pixel: torch.Tensor, index: torch.Tensor | int, dim: int) -> torch.Tensor:
        """Dimensions ``dim, dim + 1`` of sample ``index`` in each pixel: (N,2) float32 in ``[0,1)``."""
        idx = torch.as_tensor(index, dtype=torch.int64, device=pixel.device).expand(pixel.shape)
        if self.name == "independent":
            return torch.stack(
                [hash_uniform(pixel, idx, dim, self.seed), hash_uniform(pixel, idx, dim + 1, self.seed)], 1
            )
        if self.name == "stratified":
            return self._stratified(pixel, idx, dim)
        if self.name == "halton":
            s0, s1 = _seed(pixel, dim, self.seed, 1), _seed(pixel, dim, self.seed, 2)
            x = scrambled_radical_inverse(2, idx, s0)
            y = scrambled_radical_inverse(3, idx, s1)
            return torch.stack([x, y], 1).float().clamp(max=1.0 - 2.0**-24)
        shuffled = owen_scramble(idx, _seed(pixel, dim, self.seed, 3))
        x, y = sobol_2d(shuffled)
        x = owen_scramble(x, _seed(pixel, dim, self.seed, 4))
        y = owen_scramble(y, _seed(pixel, dim, self.seed, 5))
        return torch.stack([to_unit_float(x), to_unit_float(y)], 1)

    def get_1d(self, pixel: torch.Tensor, index: torch.Tensor | int, dim: int) -> torch.Tensor:
        """Dimension ``dim`` of sample ``index``: the first of the pair starting at ``dim``."""
        return self.get_2d(pixel, index, dim)[:, 0]

    def _stratified(self, pixel: torch.Tensor, idx: torch.Tensor, dim: int) -> torch.Tensor:
        nx = math.isqrt(self.spp)
        while self.spp % nx:
            nx -= 1
        ny = self.spp // nx
        # Samples beyond spp wrap into a fresh random order of the strata.
        rnd, local = idx // self.spp, idx % self.spp
        stratum = permutation_element(local, self.spp, _seed(pixel, dim, self.seed, 6) ^ (rnd & _MASK))
        jx = hash_uniform(pixel, idx, dim, self.seed)
        jy = hash_uniform(pixel, idx, dim + 1, self.seed)
        x = ((stratum % nx).float() + jx) / nx
        y = ((stratum // nx).float() + jy) / ny
        return torch.stack([x, y], 1).clamp(max=1.0 - 2.0**-24)


def make_sampler(name: str, spp: int = 1, seed: int = 0) -> Sampler:
    """A :class:`Sampler` by name, validated (the error lists the available names)."""
    return Sampler(name, spp, seed)
