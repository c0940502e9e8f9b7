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
    """Four frames through every stage, against the tensor code.

    Until the history holds ``min_history`` frames (frames 0-2) the variance is spatial and the kernels agree
    with the tensor code to float rounding (measured max 7e-6). From frame 3 on the variance is temporal,
    ``m2 - m1^2`` of reprojected moments: the reprojection's bilinear weights round differently where the
    kernel is built without FMA (x86-64-v2) and torch's kernels use it, the subtraction cancels, and the
    luminance edge-stopping weights (``exp(-|dl| / sigma)``, sigma from that variance) amplify it: measured
    on a baseline build, 4.8% of the values move by more than 1e-4, at most 6.5e-3, mean 2.6e-5 (with
    -march=native: at most 6e-6).
    """
    frames = [_frame(seed=s) for s in range(4)]
    outs, state = [], None
    for f in frames:
        out, state = svgf(f, state, SVGFParams())
        outs.append(out)
    with tensor_path:
        state = None
        for k, (f, fast) in enumerate(zip(frames, outs, strict=True)):
            ref, state = svgf(f, state, SVGFParams())
            diff = (fast - ref).abs()
            stats = (k, float(diff.max()), float(diff.mean()), float((diff > 1e-4).float().mean()))
            if k + 1 < SVGFParams().min_history:
                assert stats[1] < 1e-4, stats
            else:
                assert stats[1] < 2e-2 and stats[2] < 1e-4 and stats[3] < 0.1, stats


def test_float64_and_gradients_take_the_tensor_path():
    f = _frame(b=1)
    g = make_guides(f["depth"].double(), f["normal"].double())
    out, _ = atrous_step(f["color"].double(), torch.ones(1, 1, 23, 37, dtype=torch.float64), g)
    assert out.dtype == torch.float64
    assert not native.usable(f["color"].requires_grad_())


def test_spatial_variance_broadcasts_guides_of_batch_one_like_the_tensor_code(tensor_path):
    """One frame's guides for a batch of moments: the tensor code broadcasts them; the kernel read past them."""
    from denoise.variance import spatial_variance

    f = _frame(b=1)
    g = make_guides(f["depth"], f["normal"])
    moments = torch.rand(3, 2, 23, 37, generator=torch.Generator().manual_seed(4))
    fast = spatial_variance(moments, g, radius=2)
    with tensor_path:
        ref = spatial_variance(moments, g, radius=2)
    assert fast.shape == (3, 1, 23, 37) and bool(torch.isfinite(fast).all())
    torch.testing.assert_close(fast, ref, rtol=2e-5, atol=2e-5)


@pytest.mark.parametrize("guide_shape", [(2, 22, 37), (2, 23, 38), (3, 23, 37)], ids=["height", "width", "batch"])
def test_guides_of_another_size_are_refused_on_both_paths(tensor_path, guide_shape):
    from denoise.variance import spatial_variance

    b, h, w = guide_shape
    g = make_guides(torch.ones(b, 1, h, w), torch.ones(b, 3, h, w))
    moments = torch.rand(2, 2, 23, 37)
    with pytest.raises(ValueError, match=r"guides\.depth"):
        spatial_variance(moments, g)
    with tensor_path, pytest.raises(ValueError, match=r"guides\.depth"):
        spatial_variance(moments, g)


def test_make_guides_broadcasts_a_batch_of_one_and_refuses_other_shapes(tensor_path):
    f = _frame(b=1)
    normals = f["normal"].expand(3, 3, 23, 37)
    fast = make_guides(f["depth"], normals)
    with tensor_path:
        ref = make_guides(f["depth"], normals)
    for name in ("depth", "gradient", "normal", "label", "depth_eps"):
        assert getattr(fast, name).shape[0] == 3
        torch.testing.assert_close(getattr(fast, name), getattr(ref, name), rtol=1e-6, atol=1e-7)
    for depth, normal in ((f["depth"], f["normal"][..., :-1]), (f["depth"].expand(2, 1, 23, 37), normals),
                          (f["depth"][:, 0], f["normal"]), (f["depth"], f["normal"][:, :2])):  # fmt: skip
        with pytest.raises(ValueError, match="depth must be"):
            make_guides(depth, normal)


def test_the_wrappers_refuse_what_the_kernels_cannot_read():
    """Direct calls: no broadcasting, no other channel counts, no float64, no lum without neg_inv_l."""
    f = _frame(b=2)
    g = make_guides(f["depth"], f["normal"])
    z, grad, n, lab, eps = g.depth, g.gradient, g.normal, g.label, g.depth_eps
    args = (_B3_TAPS, _B3_CENTER, 1, 1.0, 128.0)
    with pytest.raises(ValueError, match="depth must have shape"):
        native.edge_aware_native(f["color"], z[:1], grad, n, lab, eps, *args)
    with pytest.raises(ValueError, match="normal must be a float32 CPU"):
        native.edge_aware_native(f["color"], z, grad, n.double(), lab, eps, *args)
    with pytest.raises(ValueError, match="lum and neg_inv_l"):
        native.edge_aware_native(f["color"], z, grad, n, lab, eps, *args, lum=z)
    with pytest.raises(ValueError, match="variance must have shape"):
        native.luminance_terms_native(f["color"], torch.ones(1, 1, 23, 37), 4.0, 1e-4)
    with pytest.raises(ValueError, match="normal must have shape"):
        native.guides_native(f["depth"], f["normal"][:1], 1e-3)
    with pytest.raises(ValueError, match="prev_normal must have shape"):
        native.reproject_native(f["color"], z, f["motion"], z, n, z, n[..., 1:], None, None, 0.1, 0.9, 0.01)


def test_images_beyond_int32_pixel_indices_are_refused_before_any_copy():
    """H * W >= 2^31: expanded views (no memory) reach the check, which comes before .contiguous()."""
    big = torch.zeros(1, 1, 1, 1).expand(1, 1, 65536, 32768)
    with pytest.raises(ValueError, match="2\\^31"):
        native.guides_native(big, big.expand(1, 3, 65536, 32768), 1e-3)
    with pytest.raises(ValueError, match="2\\^31"):
        native.luminance_terms_native(big.expand(1, 3, 65536, 32768), big, 4.0, 1e-4)


def test_nan_and_inf_reach_both_paths_alike(tensor_path):
    """A NaN exponent (NaN luminance), an infinite variance behind a tiny weight, a NaN history at the border."""
    f = _frame(b=1, h=9, w=11)
    g = make_guides(f["depth"], f["normal"])
    gen = torch.Generator().manual_seed(7)
    var, lum = torch.rand(1, 1, 9, 11, generator=gen), torch.rand(1, 1, 9, 11, generator=gen)
    lum[..., 4, 5], var[..., 2, 8] = float("nan"), float("inf")
    nil = -3.0 * torch.rand(1, 1, 9, 11, generator=gen)
    args = (f["color"], g, _B3_TAPS, _B3_CENTER, 1, 1.0, 128.0, var, lum, nil)
    out, v = edge_aware_average(*args)
    with tensor_path:
        ref, ref_v = edge_aware_average(*args)
    assert bool(out.isnan().any()) and bool(v.isinf().any())
    torch.testing.assert_close(out, ref, rtol=2e-5, atol=1e-6, equal_nan=True)
    torch.testing.assert_close(v, ref_v, rtol=2e-5, atol=1e-7, equal_nan=True)
    # a weight of exp(-46) = 1e-20, whose square is denormal, times an infinite variance: inf on both paths
    depth, normal = torch.ones(1, 1, 1, 2), torch.tensor([0.0, 0.0, 1.0]).view(1, 3, 1, 1).expand(1, 3, 1, 2)
    two = (torch.ones(1, 1, 1, 2), make_guides(depth, normal), [(0, 1, 1.0), (0, -1, 1.0)], 1.0)
    extra = {"variance": torch.tensor([1.0, float("inf")]).view(1, 1, 1, 2),
             "lum": torch.tensor([0.0, 46.0]).view(1, 1, 1, 2), "neg_inv_l": -torch.ones(1, 1, 1, 2)}  # fmt: skip
    _, v = edge_aware_average(*two, **extra)
    with tensor_path:
        _, ref_v = edge_aware_average(*two, **extra)
    assert v.isposinf().all() and ref_v.isposinf().all(), (v, ref_v)
    hist = torch.rand(1, 2, 9, 11, generator=gen)
    hist[..., 0, 0] = float("nan")  # read with weight 0 by taps that fall outside the image
    motion = torch.full((1, 2, 9, 11), -0.5)
    motion[:, :, 3] = float("nan")
    z, n = f["depth"], f["normal"]
    rargs = (hist, torch.ones(1, 1, 9, 11), motion, z, n, z, n)
    fast = reproject(*rargs)
    with tensor_path:
        slow = reproject(*rargs)
    assert torch.equal(fast.valid, slow.valid)
    torch.testing.assert_close(fast.history, slow.history, equal_nan=True)
