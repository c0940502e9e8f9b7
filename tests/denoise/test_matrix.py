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
        assert c.relmse > 0 and 0 <= c.high_frequency <= 1 and not math.isnan(c.temporal_rms)
    again = sampler_denoiser_matrix(cache_dir=tmp_path / "b", **SMALL)  # a fresh cache: rendered again
    assert [(c.relmse, c.temporal_rms) for c in cells] == [(c.relmse, c.temporal_rms) for c in again]
    by = {(c.sampler, c.denoiser): c for c in cells}
    assert by[("zsobol", "noisy")].high_frequency == by[("zsobol", "svgf")].high_frequency  # the input's, per sampler
    lines = matrix_table(cells)
    assert any(line.startswith("| zsobol |") for line in lines) and "(1.00)" in "\n".join(lines)
    assert matrix_figure(cells, tmp_path / "matrix.png").stat().st_size > 1000


def test_seeds_are_averaged_and_paired(tmp_path):
    from denoise.matrix import average_over_seeds, matrix_over_seeds, ratio_over_seeds

    cells = matrix_over_seeds((0, 1), cache_dir=tmp_path, **SMALL)
    assert {c.seed for c in cells} == {0, 1}
    one = {(c.sampler, c.denoiser, c.seed): c.relmse for c in cells}
    assert one[("zsobol", "svgf", 0)] != one[("zsobol", "svgf", 1)]  # another seed, other noise
    avg = {(c.sampler, c.denoiser): c.relmse for c in average_over_seeds(cells)}
    assert math.isclose(avg[("zsobol", "svgf")], (one[("zsobol", "svgf", 0)] + one[("zsobol", "svgf", 1)]) / 2)
    mean, se, n = ratio_over_seeds(cells, "relmse")[("animated_room", 1, "svgf")]
    paired = [one[("zsobol", "svgf", s)] / one[("independent", "svgf", s)] for s in (0, 1)]
    assert n == 2 and math.isclose(mean, sum(paired) / 2) and se > 0
