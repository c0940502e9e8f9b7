from __future__ import annotations

import math

import torch

from torchrt.io.png import false_color, write_png


def test_false_color_range_and_nonfinite():
    x = torch.tensor([[0.0, 0.5, 1.0, math.inf]])
    rgb = false_color(x, vmin=0.0, vmax=1.0)
    assert rgb.shape == (1, 3, 1, 4)
    # Viridis: dark purple at the low end, yellow at the high end; inf is black.
    assert rgb[0, 2, 0, 0] > rgb[0, 0, 0, 0] and rgb[0, 0, 0, 2] > 0.9 and rgb[0, 1, 0, 2] > 0.85
    assert rgb[0, :, 0, 3].tolist() == [0.0, 0.0, 0.0]
    # Monotone brightness along the map.
    lum = rgb[0].mean(0)[0, :3]
    assert bool((lum[1:] > lum[:-1]).all())


def test_false_color_log_and_auto_range(tmp_path):
    x = torch.logspace(-6, 0, 100).reshape(10, 10)
    x[0, 0] = 0.0  # not representable on a log scale -> black
    rgb = false_color(x, log=True)
    assert rgb[0, :, 0, 0].tolist() == [0.0, 0.0, 0.0]
    assert bool(torch.isfinite(rgb).all()) and float(rgb.max()) <= 1.0
    path = write_png(tmp_path / "v.png", rgb, srgb=False)
    assert path.read_bytes()[:4] == b"\x89PNG"
