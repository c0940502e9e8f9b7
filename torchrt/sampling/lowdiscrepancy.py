"""Low-discrepancy building blocks on int64 tensors holding 32-bit values.

All functions are pure and elementwise: a point depends only on its index and a seed, so
any prefix of a pixel's samples is the same however many are asked for.

References:
    B. Burley, "Practical Hash-based Owen Scrambling", JCGT 9(4), 2020.
    S. Laine, T. Karras, "Stratified Sampling for Stochastic Transparency", EGSR 2011 (the hash).
    A. Kensler, "Correlated Multi-Jittered Sampling", Pixar Technical Memo 13-01, 2013 (permute).
    I. M. Sobol', "On the distribution of points in a cube ...", 1967; pbrt-v4 ``util/lowdiscrepancy.h``.
"""

from __future__ import annotations

import torch

from torchrt.sampling.hashing import pcg_hash, signed32

__all__ = [
    "owen_scramble",
    "owen_scramble_i32",
    "permutation_element",
    "radical_inverse",
    "reverse_bits32",
    "scrambled_radical_inverse",
    "sobol_2d",
    "sobol_2d_i32",
    "to_i32",
    "to_unit_float",
]

_MASK = 0xFFFFFFFF
#: Direction numbers of Sobol dimension 1: each row of Pascal's triangle mod 2 (v_k = v_{k-1} ^ v_{k-1} >> 1).
_SOBOL_DIM1 = [1 << 31]
for _ in range(31):
    _SOBOL_DIM1.append(_SOBOL_DIM1[-1] ^ (_SOBOL_DIM1[-1] >> 1))


def to_i32(x: torch.Tensor) -> torch.Tensor:
    """int64 tensors holding uint32 values as int32 bits (int32 passes through)."""
    return x if x.dtype == torch.int32 else (x & _MASK).to(torch.int32)


def _to64(x: torch.Tensor) -> torch.Tensor:
    return x.to(torch.int64) & _MASK


def _reverse_bits_i32(x: torch.Tensor) -> torch.Tensor:
    """:func:`reverse_bits32` on int32 tensors holding uint32 bits (a GF(2) matrix, by byte tables)."""
    return _gf2_product(_REVERSE_BYTES, x)


def reverse_bits32(x: torch.Tensor) -> torch.Tensor:
    """Reverse the 32 bits of each value (int64 tensor holding unsigned 32-bit values).

    Example:
        >>> hex(int(reverse_bits32(torch.tensor([1]))[0]))
        '0x80000000'
    """
    return _to64(_reverse_bits_i32(to_i32(x)))


_LK = [signed32(c) for c in (0x6C50B47C, 0xB82F1E52, 0xC7AFE638, 0x8D22F6E6)]


def _laine_karras(x: torch.Tensor, seed: torch.Tensor) -> torch.Tensor:
    """Burley's improved Laine-Karras hash (int32 bits): each bit depends only on the bits below it."""
    x = x + seed
    for c in _LK:
        x = x ^ (x * c)
    return x


def owen_scramble_i32(x: torch.Tensor, seed: torch.Tensor) -> torch.Tensor:
    """:func:`owen_scramble` on int32 bits, ``seed`` int32 bits (wrapping arithmetic, same results)."""
    return _reverse_bits_i32(_laine_karras(_reverse_bits_i32(x), seed))


def owen_scramble(x: torch.Tensor, seed: torch.Tensor | int) -> torch.Tensor:
    """Hash-based Owen scrambling of 32-bit fixed-point values (Burley 2020, Listing 3).

    A random binary tree of flips: bit ``k`` (from the top) is flipped by a hash of the bits above it,
    which keeps every (0,m,2)-net a net while decorrelating its points. int64 in and out
    (holding 32-bit values); the arithmetic runs on int32 bits.
    """
    s = torch.as_tensor(seed, dtype=torch.int64, device=x.device)
    return _to64(owen_scramble_i32(to_i32(x), to_i32(s)))


_SOBOL_DIM1_I32 = [signed32(v) for v in _SOBOL_DIM1]


def _byte_tables(columns: list[int]) -> torch.Tensor:
    """(4, 256) int32 tables of a GF(2) matrix given by its 32 ``columns``.

    Entry ``[b, v]`` is the XOR of the columns ``8 b + k`` for the set bits ``k`` of ``v``, so the
    matrix times a 32-bit vector is the XOR of four lookups, one per byte.
    """
    rows = []
    for b in range(4):
        row = []
        for v in range(256):
            acc = 0
            for k in range(8):
                if v >> k & 1:
                    acc ^= columns[8 * b + k]
            row.append(signed32(acc))
        rows.append(row)
    return torch.tensor(rows, dtype=torch.int32)


_SOBOL_DIM1_BYTES = _byte_tables(_SOBOL_DIM1).reshape(-1)
_REVERSE_BYTES = _byte_tables([1 << (31 - k) for k in range(32)]).reshape(-1)
_ON_DEVICE: dict[tuple[int, torch.device], torch.Tensor] = {}


def _gf2_product(table: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """The GF(2) matrix of ``table`` (:func:`_byte_tables`, flattened) times each int32 ``x``: four lookups."""
    key = (id(table), x.device)
    t = _ON_DEVICE.get(key)
    if t is None:
        t = _ON_DEVICE.setdefault(key, table.to(x.device))
    flat = x.reshape(-1)
    y = t.index_select(0, flat & 255)
    for b in (1, 2, 3):
        y = y ^ t.index_select(0, ((flat >> (8 * b)) & 255) + 256 * b)
    return y.reshape(x.shape)


def sobol_2d_i32(index: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`sobol_2d` on int32 bits.

    Both dimensions are GF(2) matrices times the index (bit reversal, and the Pascal matrix for the
    second), taken one byte at a time through 256-entry tables: four lookups instead of 32
    conditional XORs.
    """
    return _reverse_bits_i32(index), _gf2_product(_SOBOL_DIM1_BYTES, index)


def sobol_2d(index: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The first two Sobol dimensions (van der Corput and Pascal) of ``index`` as 32-bit fixed point."""
    x, y = sobol_2d_i32(to_i32(index))
    return _to64(x), _to64(y)


def to_unit_float(x: torch.Tensor) -> torch.Tensor:
    """32-bit fixed point (int64, or int32 bits) to float32 in ``[0, 1)``, never 1.0 (24 bits kept)."""
    return ((x >> 8) & 0xFFFFFF).to(torch.float32) * (1.0 / (1 << 24))


def permutation_element(i: torch.Tensor, n: int, seed: torch.Tensor) -> torch.Tensor:
    """Element ``i`` of a random permutation of ``0..n-1`` chosen by ``seed`` (Kensler 2013).

    The permutation is a bijection on the next power of two; values ``>= n`` are cycled until
    they land below ``n`` (a fixed number of rounds, each masked, so no data-dependent loop).
    """
    w = n - 1
    for shift in (1, 2, 4, 8, 16):
        w |= w >> shift
    p = seed & _MASK
    out = i.clone()
    todo = torch.ones_like(i, dtype=torch.bool)
    for _ in range(64):  # P(no success in 64 rounds) < 2^-64 since n > (w+1)/2
        v = out
        v = v ^ p
        v = (v * 0xE170893D) & _MASK
        v = v ^ (p >> 16)
        v = v ^ ((v & w) >> 4)
        v = v ^ (p >> 8)
        v = (v * 0x0929EB3F) & _MASK
        v = v ^ (p >> 23)
        v = v ^ ((v & w) >> 1)
        v = (v * (1 | (p >> 27))) & _MASK
        v = (v * 0x6935FA69) & _MASK
        v = v ^ ((v & w) >> 11)
        v = (v * 0x74DCB303) & _MASK
        v = v ^ ((v & w) >> 2)
        v = (v * 0x9E501CC3) & _MASK
        v = v ^ ((v & w) >> 2)
        v = (v * 0xC860A3DF) & _MASK
        v = v & w
        v = v ^ (v >> 5)
        out = torch.where(todo, v, out)
        todo = todo & (out >= n)
        if not bool(todo.any()):
            break
    return (out + p) % n


_TABLES: dict[int, torch.Tensor] = {}


def _permutation_table(base: int) -> torch.Tensor | None:
    """All permutations of ``0..base-1`` as a (base!, base) table for bases up to 5, else None."""
    if base > 5:
        return None
    if base not in _TABLES:
        import itertools

        _TABLES[base] = torch.tensor(list(itertools.permutations(range(base))), dtype=torch.int64)
    return _TABLES[base]


def radical_inverse(base: int, index: torch.Tensor) -> torch.Tensor:
    """Radical inverse of ``index`` in ``base`` (float64 in [0, 1)).

    Example:
        >>> radical_inverse(2, torch.tensor([1, 2, 3])).tolist()
        [0.5, 0.25, 0.75]
    """
    return scrambled_radical_inverse(base, index, None)


def scrambled_radical_inverse(base: int, index: torch.Tensor, seed: torch.Tensor | None) -> torch.Tensor:
    """Radical inverse with each digit permuted by a hash of (seed, digit position, digits so far).

    This is Owen scrambling in base ``base`` (a nested random digit permutation); ``seed=None``
    gives the plain radical inverse. Float64 in ``[0, 1)``, exact to the 25 bits a float32 sample keeps.
    """
    result = torch.zeros(index.shape, dtype=torch.float64, device=index.device)
    inv = 1.0 / base
    scale = inv
    rest = index.clone()
    prefix = torch.zeros_like(index)
    for k in range(64):
        if scale < 2.0**-25:  # beyond float32 resolution (samples are float32)
            break
        digit = rest % base
        if seed is not None:
            h = pcg_hash((seed ^ pcg_hash((prefix * 0x9E3779B9 + k) & _MASK)) & _MASK)
            table = _permutation_table(base)
            if table is not None:  # small bases: all b! permutations, picked by the hash
                digit = table.to(index.device)[h % table.shape[0], digit]
            else:
                digit = permutation_element(digit, base, h)
            prefix = (prefix * base + (rest % base)) & _MASK
        result = result + digit.double() * scale
        rest = rest // base
        scale *= inv
        if seed is None and not bool((rest > 0).any()):
            break
    return result.clamp(max=1.0 - 2.0**-53)
