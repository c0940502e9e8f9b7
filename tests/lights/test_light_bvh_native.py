"""The native light BVH queries (csrc/light_bvh.cpp) against the tensor code they replace on the CPU."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import pytest
import torch

from torchrt.lights.light_bvh import LightBounds, LightBVH
from torchrt.lights.light_bvh import native as lbvh_native
from torchrt.sampling.hashing import hash_uniform

F64 = torch.float64

pytestmark = pytest.mark.skipif(
    not lbvh_native.usable(torch.zeros(1)), reason="no C++ compiler: the tensor code is all there is"
)


def _u(n: int, seed: int, dim: int = 0) -> torch.Tensor:
    idx = torch.arange(n)
    return hash_uniform(idx, 0, 2 * dim, seed).double() + hash_uniform(idx, 0, 2 * dim + 1, seed).double() * 2.0**-24


def _lights(k: int, n_inf: int, seed: int = 3) -> LightBounds:
    """Spheres, points and one- and two-sided triangles in a 10^3 box, two of zero power, and n_inf infinite lights."""
    ks, kp = k // 3, k // 4
    kt = k - ks - kp
    pos = _u(3 * k, seed).reshape(k, 3) * 10
    power = 0.1 + 5 * _u(k, seed, 1)
    power[:2] = 0
    off = (_u(6 * kt, seed, 2).reshape(kt, 2, 3) - 0.5) * 0.6
    v0 = pos[ks + kp :]
    parts = [
        LightBounds.spheres(pos[:ks], 0.05 + 0.2 * _u(ks, seed, 3), power[:ks]),
        LightBounds.points(pos[ks : ks + kp], power[ks : ks + kp]),
        LightBounds.triangles(v0, v0 + off[:, 0], v0 + off[:, 1], power[ks + kp :],
                              two_sided=torch.arange(kt) % 2 == 0),
    ]
    if n_inf:
        parts.append(LightBounds.infinite_lights(torch.ones(n_inf, dtype=F64)))
    return LightBounds.cat(*parts)


def _points(num: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    p = _u(3 * num, seed).reshape(num, 3) * 12 - 1
    n = torch.nn.functional.normalize(_u(3 * num, seed, 1).reshape(num, 3) - 0.5, dim=1)
    n[::4] = 0  # no normal
    return p, n


def _both(monkeypatch: pytest.MonkeyPatch, fn: Callable[[], Any]) -> tuple[Any, Any]:
    """``fn()`` with the native queries, then with the tensor code."""
    monkeypatch.setenv("TORCHRT_LIGHT_BVH_NATIVE", "1")
    a = fn()
    monkeypatch.setenv("TORCHRT_LIGHT_BVH_NATIVE", "0")
    b = fn()
    return a, b


@pytest.mark.parametrize(("k", "n_inf"), [(1, 0), (2, 1), (97, 0), (500, 2)])
def test_sample_and_pmf_match_the_tensor_code(monkeypatch, k, n_inf):
    bvh = LightBVH.build(_lights(k, n_inf))
    p, n = _points(2048, seed=k)
    u = _u(2048, 40 + k)
    (la, pa), (lb, pb) = _both(monkeypatch, lambda: bvh.sample(p, n, u))
    assert torch.equal(la, lb)
    torch.testing.assert_close(pa, pb, rtol=1e-12, atol=0.0)
    qa, qb = _both(monkeypatch, lambda: bvh.pmf(p, n, torch.arange(2048) % bvh.num_lights))
    torch.testing.assert_close(qa, qb, rtol=1e-12, atol=0.0)


@pytest.mark.parametrize(("threshold", "max_lights", "n_inf"), [(0.0, 4, 0), (0.3, 8, 2), (0.9, 8, 0), (0.5, 33, 1)])
def test_splitting_matches_the_tensor_code(monkeypatch, threshold, max_lights, n_inf):
    bvh = LightBVH.build(_lights(300, n_inf))
    p, n = _points(1024, seed=5)
    u = torch.stack([_u(1024, 60, d) for d in range(max_lights)], 1)
    m_tree = max_lights - (1 if n_inf else 0)
    ca, cb = _both(monkeypatch, lambda: bvh.split_cut(p, n, threshold, m_tree))
    assert torch.equal(ca, cb)
    assert int((ca >= 0).sum(1).max()) > (1 if threshold < 1 else 0)
    (la, pa, ma), (lb, pb, mb) = _both(monkeypatch, lambda: bvh.sample_split(p, n, u, threshold, max_lights))
    assert torch.equal(la, lb) and torch.equal(ma, mb)
    torch.testing.assert_close(pa, pb, rtol=1e-12, atol=0.0)
    lane, col = ma.nonzero(as_tuple=True)
    sa, sb = _both(monkeypatch, lambda: bvh.split_pmf(p[lane], n[lane], la[lane, col], threshold, max_lights))
    torch.testing.assert_close(sa, sb, rtol=1e-12, atol=0.0)
    torch.testing.assert_close(sa, pa[lane, col], rtol=1e-12, atol=0.0)
    # a light outside every slot has pmf 0 on both paths
    other = (la[:, 0] + 1) % bvh.num_lights
    oa, ob = _both(monkeypatch, lambda: bvh.split_pmf(p, n, other, threshold, max_lights))
    torch.testing.assert_close(oa, ob, rtol=1e-12, atol=0.0)
    assert math.isfinite(float(oa.sum()))


def test_cuts_wider_than_the_kernel_take_the_tensor_code(monkeypatch):
    """65 slots: the native wrapper refuses them, so the CPU path must not call it (it raised before)."""
    bvh = LightBVH.build(_lights(300, 1))
    p, n = _points(64, seed=9)
    u = torch.stack([_u(64, 61, d) for d in range(66)], 1)
    ca, cb = _both(monkeypatch, lambda: bvh.split_cut(p, n, 0.0, 65))
    assert torch.equal(ca, cb) and int((ca >= 0).sum(1).max()) > 64
    (la, pa, _), (lb, pb, _) = _both(monkeypatch, lambda: bvh.sample_split(p, n, u, 0.0, 66))
    assert torch.equal(la, lb)
    torch.testing.assert_close(pa, pb, rtol=1e-12, atol=0.0)
    sa, sb = _both(monkeypatch, lambda: bvh.split_pmf(p, n, la[:, 3].clamp(min=0), 0.0, 66))
    torch.testing.assert_close(sa, sb, rtol=1e-12, atol=0.0)


def test_a_nan_uniform_picks_a_valid_infinite_light(monkeypatch):
    bvh = LightBVH.build(_lights(20, 2))
    p, n = _points(4, seed=2)
    u = torch.full((4, 3), float("nan"), dtype=F64)
    (la, pa, _), (lb, pb, _) = _both(monkeypatch, lambda: bvh.sample_split(p, n, u, 0.5, 3))
    assert torch.equal(la, lb) and bool(torch.isin(la[:, 0], bvh.infinite_lights).all())
    torch.testing.assert_close(pa, pb, rtol=1e-12, atol=0.0, equal_nan=True)
