"""The fused CPU kernels (denoise/native.py) against the tensor code they replace, which is the reference.

Each kernel must agree with its tensor form to float32 rounding (its exp and log are polynomials of relative
error about 2e-7): on frames with surfaces, background, depth edges, random normals, mesh ids and motion.
"""

from __future__ import annotations

import pytest
import torch

from denoise import native
from denoise.filters import _B3_CENTER, _B3_TAPS, _luminance_terms, atrous_step
from denoise.guides import edge_aware_average, make_guides
from denoise.reprojection import reproject
from denoise.svgf import SVGFParams, svgf

pytestmark = pytest.mark.skipif(not native.available(), reason="no C++ compiler: the tensor path is all there is")


@pytest.fixture
def tensor_path(monkeypatch):
    """Run the block under DENOISE_NATIVE=0 (the tensor reference)."""

    class Switch:
        def __enter__(self):
            monkeypatch.setenv("DENOISE_NATIVE", "0")

        def __exit__(self, *exc):
            monkeypatch.setenv("DENOISE_NATIVE", "1")

    return Switch()


def _frame(b: int = 2, h: int = 23, w: int = 37, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    depth = 2.0 + torch.rand(b, 1, h, w, generator=g) * 0.05 + (torch.arange(w) > w // 2).float() * 3.0
    depth[:, :, :4, :5] = float("inf")  # background
    normal = torch.randn(b, 3, h, w, generator=g) * 0.1
    normal[:, 2] += 1.0
    normal[:, :, 7, 9] = 0.0  # a zero normal
    return {
        "color": torch.rand(b, 3, h, w, generator=g),
        "albedo": 0.2 + 0.8 * torch.rand(b, 3, h, w, generator=g),
        "depth": depth,
        "normal": normal,
        "mesh_id": (torch.arange(w) > w // 2).float().expand(b, 1, h, w).contiguous(),
        "motion": torch.randn(b, 2, h, w, generator=g) * 1.5,
    }


def test_guides_match(tensor_path):
    f = _frame()
    fast = make_guides(f["depth"], f["normal"])
    with tensor_path:
        ref = make_guides(f["depth"], f["normal"])
    for name in ("depth", "gradient", "normal", "label", "depth_eps"):
        torch.testing.assert_close(getattr(fast, name), getattr(ref, name), rtol=1e-6, atol=1e-7)
    torch.testing.assert_close(fast.slope_table(), ref.slope_table())


@pytest.mark.parametrize("stride", [1, 2, 8])
@pytest.mark.parametrize("with_luminance", [False, True])
def test_edge_aware_average_matches(tensor_path, stride, with_luminance):
    f = _frame()
    g = make_guides(f["depth"], f["normal"])
    gen = torch.Generator().manual_seed(stride)
    var = torch.rand(2, 1, 23, 37, generator=gen)
    lum = torch.rand(2, 1, 23, 37, generator=gen) if with_luminance else None
    nil = -3.0 * torch.rand(2, 1, 23, 37, generator=gen) if with_luminance else None
    args = (f["color"], g, _B3_TAPS, _B3_CENTER, stride, 1.0 * stride, 128.0, var, lum, nil)
    out, v = edge_aware_average(*args)
    with tensor_path:
        ref, ref_v = edge_aware_average(*args)
    torch.testing.assert_close(out, ref, rtol=2e-5, atol=1e-6)
    torch.testing.assert_close(v, ref_v, rtol=2e-5, atol=1e-7)


def test_spatial_window_with_an_active_mask_matches(tensor_path):
    f = _frame(b=1)
    g = make_guides(f["depth"], f["normal"])
    taps = [(ky, kx, 1.0) for ky in range(-3, 4) for kx in range(-3, 4) if ky or kx]
    active = torch.rand(23, 37, generator=torch.Generator().manual_seed(1)) < 0.3
    out, _ = edge_aware_average(f["color"][:, :2], g, taps, 1.0, active=active)
    with tensor_path:
        ref, _ = edge_aware_average(f["color"][:, :2], g, taps, 1.0)
    torch.testing.assert_close(out[..., active], ref[..., active], rtol=2e-5, atol=1e-6)
    assert torch.equal(out[..., ~active], f["color"][:, :2][..., ~active])


def test_luminance_terms_match(tensor_path):
    f = _frame()
    var = torch.rand(2, 1, 23, 37)
    lum, nil = _luminance_terms(f["color"], var, 4.0, 1e-4)
    with tensor_path:
        ref_lum, ref_nil = _luminance_terms(f["color"], var, 4.0, 1e-4)
    torch.testing.assert_close(lum, ref_lum)
    torch.testing.assert_close(nil, ref_nil, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("with_ids", [False, True])
def test_reprojection_matches(tensor_path, with_ids):
    cur, prev = _frame(seed=1), _frame(seed=2)
    prev["depth"] = torch.where(torch.isinf(prev["depth"]), prev["depth"], cur["depth"] * 1.03)
    hist = torch.rand(2, 5, 23, 37)
    hlen = torch.randint(0, 9, (2, 1, 23, 37)).float()
    ids = (cur["mesh_id"], prev["mesh_id"]) if with_ids else (None, None)
    args = (hist, hlen, cur["motion"], cur["depth"], cur["normal"], prev["depth"], prev["normal"], *ids)
    fast = reproject(*args)
    with tensor_path:
        ref = reproject(*args)
    assert torch.equal(fast.valid, ref.valid) and 0.1 < float(ref.valid.float().mean()) < 0.99
    torch.testing.assert_close(fast.history, ref.history, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(fast.history_len, ref.history_len, rtol=1e-5, atol=1e-5)


def test_a_whole_svgf_sequence_matches(tensor_path):
    """Four frames through every stage: rounding differences of a few ulp meet steep luminance weights (a variance
    near 0 makes ``exp(-|dl| / sigma)`` sensitive), so a few pixels move by up to 1e-3 while the mean stays ~1e-6."""
    frames = [_frame(seed=s) for s in range(4)]
    outs, state = [], None
    for f in frames:
        out, state = svgf(f, state, SVGFParams())
        outs.append(out)
    with tensor_path:
        state = None
        for f, fast in zip(frames, outs, strict=True):
            ref, state = svgf(f, state, SVGFParams())
            diff = (fast - ref).abs()
            assert float(diff.max()) < 3e-3 and float(diff.mean()) < 2e-5, (float(diff.max()), float(diff.mean()))


def test_float64_and_gradients_take_the_tensor_path():
    f = _frame(b=1)
    g = make_guides(f["depth"].double(), f["normal"].double())
    out, _ = atrous_step(f["color"].double(), torch.ones(1, 1, 23, 37, dtype=torch.float64), g)
    assert out.dtype == torch.float64
    assert not native.usable(f["color"].requires_grad_())
