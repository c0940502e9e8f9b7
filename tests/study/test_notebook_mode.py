"""The notebooks' modes: quick unless told otherwise, and the least figure size of the docs build."""

from __future__ import annotations

import pytest

from torchrt.study.notebook_mode import figure_resolution, quick_mode


def test_quick_is_the_default_and_zero_means_full():
    assert quick_mode({}) and quick_mode({"TORCHRT_QUICK": "1"}) and not quick_mode({"TORCHRT_QUICK": "0"})
    assert figure_resolution((32, 32), (128, 128), {"TORCHRT_QUICK": "0"}) == (128, 128)


@pytest.mark.parametrize(
    ("quick", "least", "want"),
    [((32, 32), "160x120", (160, 160)), ((24, 16), "160x120", (180, 120)), ((256, 192), "160x120", (256, 192)),
     ((48, 32), "160x120", (180, 120)), ((7, 3), "10x10", (24, 10))],
)  # fmt: skip
def test_the_least_size_scales_up_keeping_the_aspect(quick, least, want):
    got = figure_resolution(quick, (999, 999), {"TORCHRT_FIGURE_MIN_RES": least})
    assert got == want
    w, h = (int(x) for x in least.split("x"))
    assert got[0] >= w and got[1] >= h
    assert abs(got[0] / got[1] - quick[0] / quick[1]) < 0.5


@pytest.mark.parametrize("bad", ["160", "160x", "ax120", "0x120", "160x120x2"])
def test_a_malformed_least_size_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="TORCHRT_FIGURE_MIN_RES must be WIDTHxHEIGHT"):
        figure_resolution((32, 32), (64, 64), {"TORCHRT_FIGURE_MIN_RES": bad})
