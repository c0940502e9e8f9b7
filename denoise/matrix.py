"""The sampler x denoiser matrix: does a better sample pattern still help after a denoiser, and which?

Lesson L8 of the talk says that blue-noise error (ZSobol, which spreads the error of neighbouring
pixels apart) sits at high frequencies, "which denoisers remove better". This module measures it:
for each scene, samples per pixel and sampler it renders a short animated sequence with torchrt,
runs every denoiser over it, and scores the result after the warm-up frames against references
shared by all samplers (two independent halves, so that the temporal metric can cancel their
noise). Besides the errors after denoising it records where the error of the noisy input sits in
frequency: the fraction of its power above half the Nyquist frequency
(:func:`torchrt.study.high_frequency_fraction`, averaged over the frames). Emitters seen directly
are hidden, as in the light lessons: at 1 spp a single sample that lands on a light's edge pixel
(10.7 where the reference has 0.07) would otherwise decide a cell's relMSE by itself.

``torchrt study --lesson L19`` runs it (the ``torchrt.lessons`` entry point); :func:`matrix_table`
and :func:`matrix_figure` give the table and the heat map of ``benchmarks/RESULTS.md``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from denoise.evaluate import evaluate

if TYPE_CHECKING:
    from torchrt.study import LessonResult

__all__ = [
    "DENOISERS", "MATRIX_SEEDS", "SAMPLERS", "MatrixCell", "average_over_seeds", "lesson_l19", "matrix_figure",
    "matrix_over_seeds", "matrix_table", "ratio_over_seeds", "sampler_denoiser_matrix",
]  # fmt: skip

SAMPLERS = ("independent", "stratified", "sobol", "pmj02", "zsobol")
#: The denoisers of the matrix; those needing ``pyoidn`` are left out where it is missing.
DENOISERS = ("noisy", "atrous", "bilateral", "svgf", "oidn", "temporal_oidn")
SCENES_DIR = Path(__file__).resolve().parents[1] / "scenes"
#: Seeds of the noisy frames in the full L19 (each cell's numbers are means over them).
MATRIX_SEEDS = (0, 1, 2, 3)


@dataclass(frozen=True)
class MatrixCell:
    """One (scene, spp, sampler, denoiser) cell, means over the frames after the warm-up.

    Attributes:
        relmse: relMSE against the reference.
        flip: HDR-FLIP (NaN without ``flip-evaluator``).
        temporal_rms: the temporal error with the references' noise removed.
        high_frequency: the noisy input's error power above half the Nyquist frequency (the same for every
            denoiser of a sampler).
        seed: the seed of the noisy frames (rerunning the cell with it gives the same numbers).
    """

    scene: str
    spp: int
    sampler: str
    denoiser: str
    relmse: float
    flip: float
    temporal_rms: float
    high_frequency: float
    seed: int = 0


def _high_frequency(frames: Sequence[dict[str, torch.Tensor]], refs: Sequence[torch.Tensor], start: int) -> float:
    from torchrt.channels import luminance
    from torchrt.study import high_frequency_fraction

    values = [high_frequency_fraction(luminance(f["color"] - r, dim=1, keepdim=True)[0, 0])
              for f, r in zip(frames, refs, strict=True)]
    values = values[start:] or values
    return sum(values) / len(values)


def _available(denoisers: Sequence[str]) -> list[str]:
    try:
        import pyoidn  # noqa: F401
    except ImportError:
        return [d for d in denoisers if d not in ("oidn", "temporal_oidn")]
    return list(denoisers)


def sampler_denoiser_matrix(
    scenes: Sequence[str | Path] = ("animated_room.json", "animated_textured.json"),
    spps: Sequence[int] = (1, 4),
    samplers: Sequence[str] = SAMPLERS,
    denoisers: Sequence[str] = DENOISERS,
    frames: int = 8,
    warmup: int = 4,
    resolution: tuple[int, int] = (96, 72),
    reference_spp: int = 256,
    seed: int = 0,
    cache_dir: Path | None = None,
    max_depth: int = 3,
) -> list[MatrixCell]:
    """Every cell of the matrix (see the module docstring).

    Args:
        scenes: animated scene files (names are looked up in ``scenes/``).
        spps: samples per pixel of the noisy frames.
        samplers: torchrt samplers.
        denoisers: names of :data:`denoise.METHODS` (OIDN methods are skipped without ``pyoidn``).
        frames: frames per sequence; the scores are means over frames ``warmup ...``.
        warmup: frames of history before scoring.
        resolution: ``(width, height)``.
        reference_spp: samples of each reference (two halves).
        seed: seed of the noisy frames (the references use their own, shared by every cell).
        cache_dir: where frames and references are cached.
        max_depth: path depth.
    """
    import torchrt
    from torchrt.execution import REFERENCE_SEED_OFFSET

    cache = Path(cache_dir) if cache_dir is not None else Path.home() / ".cache" / "torchrt" / "matrix"
    methods = _available(denoisers)
    cells = []
    for scene in scenes:
        path = Path(scene) if Path(scene).is_file() else SCENES_DIR / str(scene)
        common: dict[str, Any] = {"overrides": {"resolution": list(resolution)}, "progress": False,
                                  "max_depth": max_depth, "hide_emitters": True}  # fmt: skip
        # one reference per scene (the default sampler), shared by every spp and sampler
        ref = torchrt.render_sequence(path, range(frames), 1, reference_spp=reference_spp, cache_dir=cache,
                                      seed=seed, reference_seed=REFERENCE_SEED_OFFSET, reference_halves=True,
                                      **common)  # fmt: skip
        assert ref.references is not None and ref.reference_halves is not None
        for spp in spps:
            for sampler in samplers:
                seq = torchrt.render_sequence(path, range(frames), spp, seed=seed, sampler=sampler, **common)
                noisy = [dict(o.items()) for o in seq.outputs]
                results = evaluate(noisy, ref.references, methods, warmup=warmup, progress=False,
                                   reference_halves=ref.reference_halves)  # fmt: skip
                hf = _high_frequency(noisy, ref.references, warmup)
                for r in results:
                    cells.append(MatrixCell(path.stem, spp, sampler, r.name, r.mean("relmse", warmup),
                                            r.mean("flip", warmup), r.temporal.get("rms_after_warmup", float("nan")),
                                            hf, seed))  # fmt: skip
    return cells


def matrix_over_seeds(seeds: Sequence[int], **options: Any) -> list[MatrixCell]:
    """:func:`sampler_denoiser_matrix` once per seed of the noisy frames (the references stay shared)."""
    return [cell for seed in seeds for cell in sampler_denoiser_matrix(seed=seed, **options)]


def average_over_seeds(cells: Sequence[MatrixCell]) -> list[MatrixCell]:
    """One cell per (scene, spp, sampler, denoiser): the means of its seeds' metrics (``seed`` is the first)."""
    groups: dict[tuple[str, int, str, str], list[MatrixCell]] = {}
    for c in cells:
        groups.setdefault((c.scene, c.spp, c.sampler, c.denoiser), []).append(c)
    out = []
    for (scene, spp, sampler, denoiser), group in groups.items():
        def mean(field: str, group: list[MatrixCell] = group) -> float:
            return sum(getattr(c, field) for c in group) / len(group)

        out.append(MatrixCell(scene, spp, sampler, denoiser, mean("relmse"), mean("flip"), mean("temporal_rms"),
                              mean("high_frequency"), group[0].seed))  # fmt: skip
    return out


def ratio_over_seeds(
    cells: Sequence[MatrixCell], metric: str = "flip", sampler: str = "zsobol", base: str = "independent"
) -> dict[tuple[str, int, str], tuple[float, float, int]]:
    """Per (scene, spp, denoiser): ``(mean, standard error, seeds)`` of ``metric(sampler) / metric(base)``.

    The ratios are paired by seed (both samplers' frames of one seed); the standard error is NaN for one seed.
    """
    by = {(c.scene, c.spp, c.sampler, c.denoiser, c.seed): getattr(c, metric) for c in cells}
    ratios: dict[tuple[str, int, str], list[float]] = {}
    for (scene, spp, s, d, seed), v in by.items():
        if s == sampler and (scene, spp, base, d, seed) in by:
            ratios.setdefault((scene, spp, d), []).append(v / by[(scene, spp, base, d, seed)])
    out = {}
    for key, r in ratios.items():
        n = len(r)
        m = sum(r) / n
        se = (sum((x - m) ** 2 for x in r) / (n - 1) / n) ** 0.5 if n > 1 else float("nan")
        out[key] = (m, se, n)
    return out


def _index(cells: Sequence[MatrixCell]) -> dict[tuple[str, int, str, str], MatrixCell]:
    """The cells by (scene, spp, sampler, denoiser), averaged over seeds where there are several."""
    return {(c.scene, c.spp, c.sampler, c.denoiser): c for c in average_over_seeds(cells)}


def matrix_table(cells: Sequence[MatrixCell], metric: str = "relmse") -> list[str]:
    """Markdown rows of the matrix: per scene and spp, one row per sampler, one column per denoiser.

    Each cell is ``metric`` and, in brackets, its ratio to the independent sampler's; a column gives the noisy
    input's high-frequency fraction.
    """
    idx = _index(cells)
    denoisers = list(dict.fromkeys(c.denoiser for c in cells))
    lines = []
    for scene in dict.fromkeys(c.scene for c in cells):
        for spp in sorted({c.spp for c in cells if c.scene == scene}):
            lines += [f"{scene}, {spp} spp ({metric}; in brackets: relative to independent):", "",
                      "| sampler | error power above half Nyquist | " + " | ".join(denoisers) + " |",
                      "|---|---:|" + "---:|" * len(denoisers)]  # fmt: skip
            for sampler in dict.fromkeys(c.sampler for c in cells if c.scene == scene and c.spp == spp):
                row = [sampler, f"{idx[(scene, spp, sampler, denoisers[0])].high_frequency:.2f}"]
                for d in denoisers:
                    v = getattr(idx[(scene, spp, sampler, d)], metric)
                    base = getattr(idx.get((scene, spp, "independent", d), idx[(scene, spp, sampler, d)]), metric)
                    row.append(f"{v:.4g} ({v / base:.2f})")
                lines.append("| " + " | ".join(row) + " |")
            lines.append("")
    return lines


def matrix_figure(cells: Sequence[MatrixCell], path: str | Path, metric: str = "relmse") -> Path:
    """A heat map per scene and spp: ``metric`` relative to the independent sampler, samplers x denoisers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    idx = _index(cells)
    groups = list(dict.fromkeys((c.scene, c.spp) for c in cells))
    denoisers = list(dict.fromkeys(c.denoiser for c in cells))
    samplers = list(dict.fromkeys(c.sampler for c in cells))
    fig, axes = plt.subplots(1, len(groups), figsize=(1.0 + 1.1 * len(denoisers) * len(groups), 3.2), squeeze=False)
    for ax, (scene, spp) in zip(axes[0], groups, strict=True):
        grid = torch.tensor([[getattr(idx[(scene, spp, s, d)], metric)
                              / getattr(idx[(scene, spp, "independent", d)], metric) for d in denoisers]
                             for s in samplers])  # fmt: skip
        im = ax.imshow(grid.numpy(), cmap="RdBu_r", vmin=0.5, vmax=1.5)
        for i in range(len(samplers)):
            for j in range(len(denoisers)):
                ax.text(j, i, f"{float(grid[i, j]):.2f}", ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(denoisers)), denoisers, rotation=45, ha="right", fontsize=7)
        ax.set_yticks(range(len(samplers)), samplers, fontsize=7)
        ax.set_title(f"{scene}, {spp} spp", fontsize=8)
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8, label=f"{metric} / independent's")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def lesson_l19(quick: bool = False, cache_dir: Path | None = None) -> LessonResult:
    """L19 (beyond the talk): does blue noise still help after each denoiser? The sampler x denoiser matrix."""
    from torchrt.study import LessonResult

    t0 = time.perf_counter()
    seeds: Sequence[int] = (0,)
    if quick:
        kw: dict[str, Any] = {"scenes": ("animated_room.json",), "spps": (1,), "frames": 6, "warmup": 2,
                              "resolution": (48, 36), "reference_spp": 64, "samplers": ("independent", "zsobol")}
    else:
        kw, seeds = {}, MATRIX_SEEDS
    cache = Path(cache_dir) / "l19" if cache_dir is not None else None
    cells = matrix_over_seeds(seeds, cache_dir=cache, **kw)
    groups = sorted({(c.scene, c.spp) for c in cells})
    denoisers = list(dict.fromkeys(c.denoiser for c in cells))
    # FLIP where it is installed: a perceptual error, not decided by a few bright pixels as relMSE can be
    metric = "flip" if all(c.flip == c.flip for c in cells) else "relmse"
    per_seed = ratio_over_seeds(cells, metric)
    mean_ratio = {d: sum(per_seed[(s, n, d)][0] for s, n in groups) / len(groups) for d in denoisers}
    # the standard error of the mean over groups, from each group's own spread over the seeds
    se = {d: (sum(per_seed[(s, n, d)][1] ** 2 for s, n in groups) ** 0.5) / len(groups) for d in denoisers}
    spread = "" if len(seeds) == 1 else " +- "
    fig = f"zsobol / independent {metric} ({len(seeds)} seed{'s' * (len(seeds) > 1)}): " + ", ".join(
        f"{d} {r:.2f}" + (f"{spread}{se[d]:.3f}" if spread else "") for d, r in mean_ratio.items())
    agrees = all(r <= 1.05 for r in mean_ratio.values())
    numbers = {f"zsobol_over_independent_{metric}_{d}": r for d, r in mean_ratio.items()}
    return LessonResult("L19", f"{len(groups)} scene/spp groups x {len({c.sampler for c in cells})} samplers",
                        "(beyond the talk) blue noise error is high-frequency, which denoisers remove better", fig,
                        agrees, numbers, time.perf_counter() - t0, 0)  # fmt: skip
