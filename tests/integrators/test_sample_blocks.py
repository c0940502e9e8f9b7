"""Sample blocks rendered apart merge into exactly the image of one render (the basis of distributed renders)."""

import pytest
import torch

import torchrt
from torchrt.rendering import merge_samples, render_samples


@pytest.fixture(scope="module")
def scene():
    return torchrt.load_scene("scenes/cornell_box.json", resolution=[24, 16])


@pytest.mark.parametrize("sampler", ["independent", "sobol"])
def test_blocks_in_any_order_and_batch_equal_one_render(scene, sampler):
    kw = {"sampler": sampler, "seed": 3, "max_depth": 4}
    ref = torchrt.render(scene, spp=8, **kw)
    blocks = [
        render_samples(scene, 5, 8, spp=8, **kw),
        render_samples(scene, 0, 1, spp=8, batch_lanes=100, **kw),
        render_samples(scene, 1, 5, spp=8, **kw),
    ]
    out = merge_samples(scene, blocks, spp=8, **kw)
    assert set(out) == set(ref)
    for name in ref:
        assert torch.equal(ref[name], out[name]), name


def test_block_shapes_and_clamp_pass_through(scene):
    b = render_samples(scene, 2, 4, spp=4, clamp=0.5)
    assert (b.start, b.stop) == (2, 4)
    assert b.channels["color"].shape == (2, 24 * 16, 3)
    c = b.channels["color"]
    lum = 0.2126 * c[..., 0] + 0.7152 * c[..., 1] + 0.0722 * c[..., 2]
    assert float(lum.max()) <= 0.5 * (1 + 1e-5)


def test_bad_ranges_and_options_are_refused(scene):
    with pytest.raises(ValueError, match="start < stop"):
        render_samples(scene, 3, 3, spp=4)
    with pytest.raises(ValueError, match="adaptive"):
        render_samples(scene, 0, 1, spp=4, adaptive="quality")
    with pytest.raises(ValueError, match="no option"):
        render_samples(scene, 0, 1, spp=4, max_dept=3)
    b0, b2 = render_samples(scene, 0, 1, spp=3), render_samples(scene, 2, 3, spp=3)
    with pytest.raises(ValueError, match="gaps or overlaps"):
        merge_samples(scene, [b0, b2], spp=3)
    with pytest.raises(ValueError, match="cover"):
        merge_samples(scene, [b0], spp=3)


def test_moments_channel_is_the_mean_luminance_and_its_square(scene):
    out = torchrt.render(scene, spp=8, seed=5)
    block = render_samples(scene, 0, 8, spp=8, seed=5)
    c = block.channels["color"].double()
    lum = 0.2126 * c[..., 0] + 0.7152 * c[..., 1] + 0.0722 * c[..., 2]  # (8, P)
    h, w = out["color"].shape[2:]
    m1 = lum.mean(0).reshape(h, w)
    m2 = (lum * lum).mean(0).reshape(h, w)
    torch.testing.assert_close(out["moments"][0, 0].double(), m1, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(out["moments"][0, 1].double(), m2, rtol=1e-5, atol=1e-6)
    assert float((out["moments"][0, 1] - out["moments"][0, 0] ** 2).min()) > -1e-5
