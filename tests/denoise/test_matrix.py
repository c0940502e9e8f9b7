"""The sampler x denoiser matrix: every cell present, reproducible from its seed, the table and the heat map."""

from __future__ import annotations

import math

from denoise.matrix import matrix_figure, matrix_table, sampler_denoiser_matrix

SMALL = {"scenes": ("animated_room.json",), "spps": (1,), "samplers": ("independent", "zsobol"),
         "denoisers": ("noisy", "svgf"), "frames": 3, "warmup": 1, "resolution": (16, 12), "reference_spp": 4,
         "max_depth": 2}  # fmt: skip


def test_cells_are_complete_and_reproducible(tmp_path):
    cells = sampler_denoiser_matrix(cache_dir=tmp_path / "a", **SMALL)
    assert {(c.sampler, c.denoiser) for c in cells} == {(s, d) for s in ("independent", "zsobol")
                                                         for d in ("noisy", "svgf")}  # fmt: skip
    for c in cells:
        assert math.isfinite(c.relmse) and 0 <= c.high_frequency <= 1 and not math.isnan(c.temporal_rms)
    again = sampler_denoiser_matrix(cache_dir=tmp_path / "b", **SMALL)  # a fresh cache: rendered again
    assert [(c.relmse, c.temporal_rms) for c in cells] == [(c.relmse, c.temporal_rms) for c in again]
    by = {(c.sampler, c.denoiser): c for c in cells}
    assert by[("zsobol", "noisy")].high_frequency == by[("zsobol", "svgf")].high_frequency  # the input's, per sampler
    for sampler in ("independent", "zsobol"):  # SVGF lowers the error of either input (measured: 0.77x, 0.89x)
        assert by[(sampler, "svgf")].relmse < 0.95 * by[(sampler, "noisy")].relmse
    lines = matrix_table(cells)
    assert any(line.startswith("| zsobol |") for line in lines) and "(1.00)" in "\n".join(lines)
    _assert_heat_map(matrix_figure(cells, tmp_path / "matrix.png"), by)


def _assert_heat_map(path, by):
    """Each cell of the map is drawn in the colour of its ratio to the independent sampler (RdBu_r, 0.5 to 1.5)."""
    import matplotlib
    import numpy as np
    from PIL import Image

    pixels = np.asarray(Image.open(path).convert("RGB")).astype(int)
    cmap = matplotlib.colormaps["RdBu_r"]
    for (sampler, denoiser), cell in by.items():
        ratio = cell.relmse / by[("independent", denoiser)].relmse
        rgb = np.array([round(255 * v) for v in cmap(ratio - 0.5)[:3]])
        covered = int((np.abs(pixels - rgb).max(axis=2) <= 2).sum())
        assert covered > 5000, (sampler, denoiser, ratio, covered)  # a cell is about 11,500 pixels


def test_seeds_are_averaged_and_paired(tmp_path):
    from denoise.matrix import average_over_seeds, matrix_over_seeds, ratio_over_seeds

    cells = matrix_over_seeds((0, 1), cache_dir=tmp_path, **SMALL)
    assert {c.seed for c in cells} == {0, 1}
    one = {(c.sampler, c.denoiser, c.seed): c.relmse for c in cells}
    a, b = one[("zsobol", "svgf", 0)], one[("zsobol", "svgf", 1)]
    assert math.isfinite(a) and math.isfinite(b) and a != b  # another seed, other noise
    avg = {(c.sampler, c.denoiser): c.relmse for c in average_over_seeds(cells)}
    assert math.isclose(avg[("zsobol", "svgf")], (one[("zsobol", "svgf", 0)] + one[("zsobol", "svgf", 1)]) / 2)
    mean, se, n = ratio_over_seeds(cells, "relmse")[("animated_room", 1, "svgf")]
    paired = [one[("zsobol", "svgf", s)] / one[("independent", "svgf", s)] for s in (0, 1)]
    assert n == 2 and math.isclose(mean, sum(paired) / 2) and math.isclose(se, abs(paired[0] - paired[1]) / 2)
