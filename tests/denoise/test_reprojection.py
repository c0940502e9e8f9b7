from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from denoise import bilinear_taps, pixel_centers, reproject, warp


def _guides(h, w, depth=2.0):
    z = torch.full((1, 1, h, w), depth)
    n = torch.zeros(1, 3, h, w)
    n[:, 2] = 1.0
    return z, n


def _pattern(h, w, c=3, seed=0):
    return torch.rand(1, c, h, w, generator=torch.Generator().manual_seed(seed))


def test_pixel_centres_are_at_half_integers():
    c = pixel_centers(2, 3)
    assert c.shape == (1, 2, 2, 3)
    assert c[0, 0, 1].tolist() == [0.5, 1.5, 2.5] and c[0, 1, :, 0].tolist() == [0.5, 1.5]


def test_identity_motion_returns_history_exactly():
    h, w = 9, 11
    hist = _pattern(h, w)
    z, n = _guides(h, w)
    length = torch.full((1, 1, h, w), 3.0)
    r = reproject(hist, length, torch.zeros(1, 2, h, w), z, n, z, n)
    assert torch.equal(r.history, hist)
    assert r.valid.all() and torch.equal(r.history_len, length)


@pytest.mark.parametrize(("mx", "my"), [(-3, 0), (2, -1), (0, 4)])
def test_integer_translation_moves_pattern_by_the_right_pixels(mx, my):
    h, w = 12, 14
    prev = _pattern(h, w)
    z, n = _guides(h, w)
    motion = torch.tensor([float(mx), float(my)]).view(1, 2, 1, 1).expand(1, 2, h, w)
    r = reproject(prev, torch.ones(1, 1, h, w), motion, z, n, z, n)
    for i in range(h):
        for j in range(w):
            pi, pj = i + my, j + mx
            inside = 0 <= pi < h and 0 <= pj < w
            assert bool(r.valid[0, 0, i, j]) == inside
            if inside:
                assert torch.equal(r.history[0, :, i, j], prev[0, :, pi, pj])
            else:
                assert r.history_len[0, 0, i, j] == 0 and torch.all(r.history[0, :, i, j] == 0)


def test_fractional_motion_matches_grid_sample_in_the_interior():
    h, w = 10, 12
    prev = _pattern(h, w)
    z, n = _guides(h, w)
    g = torch.Generator().manual_seed(1)
    motion = torch.rand(1, 2, h, w, generator=g) * 2 - 1
    r = reproject(prev, torch.ones(1, 1, h, w), motion, z, n, z, n)
    prev_xy = pixel_centers(h, w) + motion
    grid = torch.stack([prev_xy[:, 0] / w * 2 - 1, prev_xy[:, 1] / h * 2 - 1], dim=-1)
    oracle = F.grid_sample(prev, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    interior = (slice(None), slice(None), slice(2, h - 2), slice(2, w - 2))
    torch.testing.assert_close(r.history[interior], oracle[interior], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(warp(prev, motion)[interior], oracle[interior])


def test_bilinear_weights_sum_to_one():
    motion = torch.randn(2, 2, 5, 6, generator=torch.Generator().manual_seed(2)) * 3
    col, _, weight, inside = bilinear_taps(motion)
    assert col.dtype == torch.int64 and weight.shape == (2, 4, 5, 6)
    torch.testing.assert_close(weight.sum(1), torch.ones(2, 5, 6))
    assert inside.dtype == torch.bool


def test_depth_jump_resets_history():
    h, w = 8, 8
    hist = _pattern(h, w)
    z, n = _guides(h, w)
    prev_z = z.clone()
    prev_z[..., :, 4:] = 5.0  # the right half was much farther away last frame
    r = reproject(hist, torch.full((1, 1, h, w), 7.0), torch.zeros(1, 2, h, w), z, n, prev_z, n)
    assert r.valid[..., :, :4].all() and not r.valid[..., :, 4:].any()
    assert torch.all(r.history_len[..., :, 4:] == 0) and torch.all(r.history_len[..., :, :4] == 7)


def test_small_relative_depth_change_keeps_history():
    h, w = 4, 4
    hist = _pattern(h, w)
    z, n = _guides(h, w)
    r = reproject(hist, torch.ones(1, 1, h, w), torch.zeros(1, 2, h, w), z, n, z * 1.05, n)
    assert r.valid.all()


def test_mesh_id_change_resets_history():
    h, w = 6, 6
    hist = _pattern(h, w)
    z, n = _guides(h, w)
    ids = torch.zeros(1, 1, h, w)
    prev_ids = ids.clone()
    prev_ids[..., 2, 3] = 4.0
    r = reproject(hist, torch.ones(1, 1, h, w), torch.zeros(1, 2, h, w), z, n, z, n, ids, prev_ids)
    assert not r.valid[0, 0, 2, 3] and r.valid.sum() == h * w - 1


def test_normal_flip_resets_history():
    h, w = 5, 5
    hist = _pattern(h, w)
    z, n = _guides(h, w)
    prev_n = n.clone()
    prev_n[:, :, 1, 1] = torch.tensor([1.0, 0.0, 0.0])
    r = reproject(hist, torch.ones(1, 1, h, w), torch.zeros(1, 2, h, w), z, n, z, prev_n)
    assert not r.valid[0, 0, 1, 1] and r.valid.sum() == h * w - 1


def test_half_pixel_motion_renormalises_over_consistent_taps():
    h, w = 1, 4
    prev = torch.tensor([[[[1.0, 3.0, 100.0, 7.0]]]])
    z, n = _guides(h, w)
    prev_z = z.clone()
    prev_z[..., 2] = 50.0  # inconsistent tap
    motion = torch.zeros(1, 2, h, w)
    motion[:, 0] = 0.5  # halfway between pixel j and j + 1
    r = reproject(prev, torch.ones(1, 1, h, w), motion, z, n, prev_z, n)
    assert r.history[0, 0, 0, 0] == 2.0  # (1 + 3) / 2
    assert r.history[0, 0, 0, 1] == 3.0  # only the consistent tap
    assert r.history[0, 0, 0, 2] == 7.0
    assert r.valid[0, 0, 0, 3] and r.history[0, 0, 0, 3] == 7.0  # its right tap lies outside the image


def test_background_reprojects_onto_background_only():
    h, w = 4, 4
    hist = _pattern(h, w)
    z, n = _guides(h, w)
    z_bg = z.clone()
    z_bg[..., 0, :] = float("inf")
    n_bg = n.clone()
    n_bg[..., 0, :] = 0.0
    r = reproject(hist, torch.ones(1, 1, h, w), torch.zeros(1, 2, h, w), z_bg, n_bg, z_bg, n_bg)
    assert r.valid.all()  # sky onto sky is consistent, with a zero normal
    r2 = reproject(hist, torch.ones(1, 1, h, w), torch.zeros(1, 2, h, w), z_bg, n_bg, z, n)
    assert not r2.valid[..., 0, :].any() and r2.valid[..., 1:, :].all()
    assert torch.isfinite(r2.history).all()


def test_shape_mismatch_is_a_clear_error():
    z, n = _guides(4, 4)
    with pytest.raises(ValueError, match="motion must have shape"):
        reproject(torch.zeros(1, 3, 4, 4), torch.zeros(1, 1, 4, 4), torch.zeros(1, 2, 4, 5), z, n, z, n)


def test_float64():
    z, n = _guides(4, 4)
    hist = _pattern(4, 4).double()
    r = reproject(hist, torch.ones(1, 1, 4, 4), torch.zeros(1, 2, 4, 4), z.double(), n.double(), z, n)
    assert r.history.dtype == torch.float64 and torch.equal(r.history, hist)
