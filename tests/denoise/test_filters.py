from __future__ import annotations

import kornia
import pytest
import torch

from denoise import (
    atrous,
    atrous_step,
    bilateral_guide,
    cross_bilateral,
    demodulate_frame,
    joint_bilateral,
    make_guides,
    variance_bilateral,
    variance_sigma,
)
from denoise.guides import edge_aware_average


def _scene_guides(scene, size=32):
    frame, _ = scene(0, size=size)
    return frame, make_guides(frame["depth"], frame["normal"])


@pytest.mark.parametrize("iterations", [1, 5])
def test_constant_image_passes_atrous_unchanged(scene, dtype, iterations):
    frame, _ = scene(0, size=32, dtype=dtype)
    g = make_guides(frame["depth"], frame["normal"])
    const = torch.full((1, 3, 32, 32), 0.37, dtype=dtype)
    var = torch.rand(1, 1, 32, 32, generator=torch.Generator().manual_seed(0), dtype=dtype)
    out, v = atrous(const, var, g, iterations)
    assert out.dtype == dtype
    assert (out - const).abs().max() < 1e-5
    assert torch.all(v >= 0) and torch.isfinite(v).all()


def test_constant_image_passes_bilateral_filters_unchanged(scene):
    frame, _ = scene(0, size=32)
    guide = bilateral_guide(frame["normal"], frame["depth"], frame["albedo"])
    const = torch.full((1, 3, 32, 32), 2.5)
    var = torch.rand(1, 1, 32, 32, generator=torch.Generator().manual_seed(1))
    assert (cross_bilateral(const, guide, 2.0, 4) - const).abs().max() < 1e-5
    assert (variance_bilateral(const, var, guide) - const).abs().max() < 1e-5
    assert (joint_bilateral(const, guide, 2.0, 3) - const).abs().max() < 1e-5


def test_guidance_equal_to_input_is_kornias_bilateral_blur():
    img = torch.rand(1, 3, 20, 24, generator=torch.Generator().manual_seed(2))
    r, s_space, s_color = 3, 1.5, 0.2
    ours = cross_bilateral(img, img, s_space, r, sigma_guide=s_color)
    ref = kornia.filters.bilateral_blur(img, 2 * r + 1, s_color, (s_space, s_space), color_distance_type="l2")
    interior = (slice(None), slice(None), slice(r, -r), slice(r, -r))  # kornia reflects the border, we drop taps
    torch.testing.assert_close(ours[interior], ref[interior], rtol=1e-4, atol=1e-5)


def test_joint_bilateral_is_cross_bilateral_with_constant_sigma(scene):
    frame, _ = scene(0, size=24)
    guide = bilateral_guide(frame["normal"], frame["depth"], frame["albedo"])
    img = demodulate_frame(frame)
    r = 3
    a = joint_bilateral(img, guide, 1.5, r)
    b = cross_bilateral(img, guide, torch.full((1, 1, 24, 24), 1.5), r)
    interior = (slice(None), slice(None), slice(r, -r), slice(r, -r))
    torch.testing.assert_close(a[interior], b[interior], rtol=1e-4, atol=1e-5)


def test_variance_sigma_grows_with_variance():
    signal = torch.ones(1, 1, 1, 3)
    var = torch.tensor([[[[0.0, 0.25, 100.0]]]])
    s = variance_sigma(var, signal, sigma_min=0.5, sigma_max=3.0, gain=1.0, eps=0.0)
    assert s.flatten().tolist() == [0.5, 1.0, 3.0]


def _edge_image(h=16, w=32, edge=16, seed=3):
    g = torch.Generator().manual_seed(seed)
    clean = torch.full((1, 3, h, w), 0.2)
    clean[..., edge:] = 1.0
    noisy = clean * -torch.log(torch.rand(1, 3, h, w, generator=g))
    return clean, noisy


@pytest.mark.parametrize("kind", ["depth", "normal"])
def test_atrous_does_not_bleed_across_a_geometric_edge(kind):
    h, w, edge = 16, 32, 16
    _, noisy = _edge_image(h, w, edge)
    z = torch.full((1, 1, h, w), 2.0)
    n = torch.zeros(1, 3, h, w)
    n[:, 2] = 1.0
    if kind == "depth":
        z[..., edge:] = 4.0
    else:
        n[:, :, :, edge:] = torch.tensor([1.0, 0.0, 0.0]).view(1, 3, 1, 1)
    var = torch.full((1, 1, h, w), 1.0)  # a large variance: only the geometry stops the filter
    out, _ = atrous(noisy, var, make_guides(z, n), 5)
    near = out[..., edge - 3 : edge].mean(dim=(0, 2, 3))  # the dark side next to the edge
    # with bleeding, the bright side (1.0) would pull this far above 0.2
    assert torch.all((near - 0.2).abs() < 0.06), near
    assert (out[..., :edge] - 0.2).abs().mean() < (noisy[..., :edge] - 0.2).abs().mean() / 2


def test_bilateral_does_not_bleed_across_a_depth_edge():
    h, w, edge = 16, 32, 16
    _, noisy = _edge_image(h, w, edge)
    z = torch.full((1, 1, h, w), 2.0)
    z[..., edge:] = 4.0
    n = torch.zeros(1, 3, h, w)
    n[:, 2] = 1.0
    guide = bilateral_guide(n, z)
    out = variance_bilateral(noisy, torch.full((1, 1, h, w), 4.0), guide)
    near = out[..., edge - 2 : edge].mean()
    assert (near - 0.2).abs() < 0.06


def test_atrous_reduces_variance_and_noise(scene):
    frame, ref = scene(0, size=32)
    g = make_guides(frame["depth"], frame["normal"])
    illum = demodulate_frame(frame)
    clean = demodulate_frame({**frame, "color": ref})
    var = torch.full((1, 1, 32, 32), 0.3)
    out, v = atrous(illum, var, g, 3)
    assert v.mean() < var.mean() / 4
    assert ((out - clean) ** 2).mean() < ((illum - clean) ** 2).mean() / 2


def test_edge_aware_average_computes_only_active_windows():
    h, w = 8, 6
    g = make_guides(torch.ones(1, 1, h, w), torch.ones(1, 3, h, w))
    x = torch.rand(1, 2, h, w, generator=torch.Generator().manual_seed(5))
    taps = [(0, 1, 1.0), (0, -1, 1.0), (1, 0, 1.0)]
    active = torch.zeros(h, w, dtype=torch.bool)
    active[0, 2] = active[1, 4] = True  # band 0-1: columns 2..4
    full, _ = edge_aware_average(x, g, taps, 1.0, band_rows=None)
    out, _ = edge_aware_average(x, g, taps, 1.0, band_rows=2, active=active)
    assert torch.equal(out[..., 2:, :], x[..., 2:, :])
    assert torch.equal(out[..., :2, :2], x[..., :2, :2]) and torch.equal(out[..., :2, 5:], x[..., :2, 5:])
    torch.testing.assert_close(out[..., active], full[..., active])
    # between the active pixels of a band: computed (the tensor path's column span) or left as they were (native)
    span = out[..., :2, 2:5]
    assert bool(((span - full[..., :2, 2:5]).abs().le(1e-6) | (span == x[..., :2, 2:5])).all())


def test_bands_do_not_change_the_result(scene):
    frame, g = _scene_guides(scene, 32)
    illum = demodulate_frame(frame)
    var = torch.full((1, 1, 32, 32), 0.3)
    from denoise.filters import _B3_CENTER, _B3_TAPS, _luminance_terms

    lum, nil = _luminance_terms(illum, var, 4.0, 1e-4)
    args = (illum, g, _B3_TAPS, _B3_CENTER, 2, 2.0, 128.0, var, lum, nil)
    a, va = edge_aware_average(*args, band_rows=3)
    b, vb = edge_aware_average(*args, band_rows=None)
    torch.testing.assert_close(a, b)
    torch.testing.assert_close(va, vb)


def test_no_nan_with_background_zero_normals_and_zero_variance():
    h, w = 8, 8
    z = torch.full((1, 1, h, w), float("inf"))
    z[..., 4:] = 3.0
    n = torch.zeros(1, 3, h, w)  # zero normals everywhere
    x = torch.rand(1, 3, h, w, generator=torch.Generator().manual_seed(6))
    out, v = atrous(x, torch.zeros(1, 1, h, w), make_guides(z, n), 5)
    assert torch.isfinite(out).all() and torch.isfinite(v).all()


def test_atrous_step_shape_errors(scene):
    _, g = _scene_guides(scene, 16)
    with pytest.raises(ValueError, match="variance"):
        atrous_step(torch.zeros(1, 3, 16, 16), torch.zeros(1, 3, 16, 16), g)
    with pytest.raises(ValueError, match="guides are for"):
        atrous_step(torch.zeros(1, 3, 8, 8), torch.zeros(1, 1, 8, 8), g)


@pytest.mark.slow
def test_compiled_atrous_matches_eager(scene):
    frame, g = _scene_guides(scene, 32)
    illum = demodulate_frame(frame)
    var = torch.full((1, 1, 32, 32), 0.3)
    a = atrous_step(illum, var, g, 2, compile=False)
    b = atrous_step(illum, var, g, 2, compile=True)
    torch.testing.assert_close(a[0], b[0], rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(a[1], b[1], rtol=1e-4, atol=1e-6)
