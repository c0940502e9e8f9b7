"""The evaluation's report: tables, figures and image sequences of :func:`denoise.evaluate.evaluate`'s results.

:func:`write_report` writes ``report.md`` (the setup, the summary over seeds, the first seed's table, every
method's parameters, relMSE per frame), ``results.json``, ``metrics.png``, ``crops.png``, ``flip.png`` (where
``flip-evaluator`` is installed) and ``images/<method>/frame_*.exr|png``; :func:`summary_table` is the table the
evaluation script prints.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from denoise.metrics import flip, flip_available, flip_map
from denoise.results import FRAME_METRICS, MethodResult, summarize
from torchrt.channels import Frame

__all__ = ["summary_table", "write_report"]


def _table(results: Sequence[MethodResult], warmup: int) -> list[str]:
    metrics = [m for m in FRAME_METRICS if results and m in results[0].per_frame]
    rms = bool(results) and "rms_after_warmup" in results[0].temporal
    head = ["method", *(f"{m} (after {warmup})" for m in metrics), f"temporal (after {warmup})",
            *([f"temporal RMS, reference noise removed (after {warmup})"] if rms else []), "s/frame"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        cells = [r.name, *(f"{r.mean(m, warmup):.4g}" for m in metrics),
                 f"{r.temporal.get('after_warmup', math.nan):.4g}",
                 *([f"{r.temporal.get('rms_after_warmup', math.nan):.4g}"] if rms else []),
                 f"{sum(r.seconds) / max(len(r.seconds), 1):.3f}"]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def summary_table(summary: dict[str, dict[str, tuple[float, float]]], seeds: int) -> list[str]:
    """Markdown rows of :func:`denoise.results.summarize`'s result: mean +- spread per method and metric."""
    metrics = [m for m in (*FRAME_METRICS, "temporal", "temporal_rms", "seconds")
               if any(m in stats for stats in summary.values())]  # fmt: skip
    lines = [f"Mean +- standard deviation over {seeds} seed(s), after the warm-up:", "",
             "| method | " + " | ".join(metrics) + " |", "|" + "---|" * (len(metrics) + 1)]  # fmt: skip
    for name, stats in summary.items():
        cells = [f"{stats[m][0]:.4g} +- {stats[m][1]:.2g}" if m in stats else "" for m in metrics]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def _display(x: torch.Tensor) -> torch.Tensor:
    """(H,W,3) display image: clip to [0, 1], sRGB gamma (approximate)."""
    return x[0].permute(1, 2, 0).clamp(0, 1) ** (1 / 2.2)


def _crop_box(h: int, w: int, mask: torch.Tensor | None, size: tuple[int, int]) -> tuple[int, int]:
    """Top-left corner of a ``size`` crop: around the mask's centre of mass, else the image centre."""
    ch, cw = size
    if mask is not None and bool(mask.any()):
        ys, xs = torch.nonzero(mask[0, 0], as_tuple=True)
        cy, cx = int(ys.float().mean()), int(xs.float().mean())
    else:
        cy, cx = h // 2, w // 2
    return min(max(cy - ch // 2, 0), h - ch), min(max(cx - cw // 2, 0), w - cw)


def write_report(
    out_dir: str | Path, results: Sequence[MethodResult], frames: Sequence[Frame], references: Sequence[torch.Tensor],
    warmup: int, setup: dict[str, Any], per_seed: Sequence[Sequence[MethodResult]] | None = None,
    track_masks: Sequence[torch.Tensor] | None = None, reference_noise: float | None = None,
) -> Path:  # fmt: skip
    """Write the report files (see the module docstring) into ``out_dir``; returns ``report.md``.

    ``results`` is the first seed's (its per-frame values, crops and images); ``per_seed`` every seed's.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seeds = list(per_seed) if per_seed is not None else [results]
    summary = summarize(seeds, warmup)
    data = {
        "setup": setup,
        "reference_temporal_noise": reference_noise,
        "summary": {n: {m: {"mean": v[0], "std": v[1]} for m, v in st.items()} for n, st in summary.items()},
        "methods": {r.name: {"params": r.params, "per_frame": r.per_frame, "seconds": r.seconds,
                             "temporal": r.temporal, "mean": {m: r.mean(m) for m in r.per_frame},
                             "mean_after_warmup": {m: r.mean(m, warmup) for m in r.per_frame}} for r in results},
        "per_seed": [{r.name: {"per_frame": r.per_frame, "temporal": r.temporal} for r in rs} for rs in seeds],
    }  # fmt: skip
    (out / "results.json").write_text(json.dumps(data, indent=1, default=float))
    metrics = [m for m in FRAME_METRICS if results and m in results[0].per_frame]
    fig, ax = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.6), squeeze=False)
    for a, m in zip(ax[0], metrics, strict=True):
        for r in results:
            (a.semilogy if m in ("relmse", "lag") else a.plot)(r.per_frame[m], label=r.name)
        a.set_title({"relmse": "relMSE (eps 0.01)", "psnr": "PSNR (sRGB)", "ssim": "SSIM (sRGB)", "flip": "HDR-FLIP",
                     "lag": "relMSE on the tracked objects"}[m], fontsize=9)  # fmt: skip
        a.axvline(warmup, color="grey", lw=0.5)
        a.set_xlabel("frame")
    ax[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "metrics.png", dpi=100)
    plt.close(fig)
    panels = [("noisy input", frames[-1]["color"])] + [(r.name, r.last) for r in results if r.last is not None]
    panels.append(("reference", references[-1]))
    h, w = references[-1].shape[-2:]
    size = (min(h, 64), min(w, 80))
    rows = [("centre", None)] + ([("tracked", track_masks[-1])] if track_masks is not None else [])
    figsize = (2.2 * len(panels), 2.2 * len(rows) * size[0] / size[1] + 0.5)
    fig, ax = plt.subplots(len(rows), len(panels), figsize=figsize, squeeze=False)
    for i, (label, mask) in enumerate(rows):
        y0, x0 = _crop_box(h, w, mask, size)
        for a, (name, img) in zip(ax[i], panels, strict=True):
            a.imshow(_display(img[..., y0 : y0 + size[0], x0 : x0 + size[1]].float()).numpy())
            a.set_title(name if i == 0 else "", fontsize=8)
            a.set_xticks([])
            a.set_yticks([])
        ax[i][0].set_ylabel(label, fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "crops.png", dpi=100)
    plt.close(fig)
    with_flip_maps = flip_available()
    if with_flip_maps:
        shown = [r for r in results if r.last is not None]
        fig, ax = plt.subplots(1, len(shown), figsize=(2.6 * len(shown), 2.4), squeeze=False)
        for a, r in zip(ax[0], shown, strict=True):
            a.imshow(flip_map(r.last, references[-1]).numpy(), cmap="magma", vmin=0, vmax=1)  # type: ignore[arg-type]
            a.set_title(f"{r.name}: {flip(r.last, references[-1]):.3f}", fontsize=8)  # type: ignore[arg-type]
            a.set_xticks([])
            a.set_yticks([])
        fig.tight_layout()
        fig.savefig(out / "flip.png", dpi=100)
        plt.close(fig)
    from torchrt.io import write_exr, write_png

    for r in results:
        for i, img in enumerate(r.outputs or []):
            write_exr(out / "images" / r.name / f"frame_{i:04d}.exr", {"color": img.float()})
            write_png(out / "images" / r.name / f"frame_{i:04d}.png", img.float())
    lines = ["# Denoiser evaluation", ""]
    lines += [f"- {k}: {v}" for k, v in setup.items()]
    if reference_noise is not None:
        lines += [f"- the references' own temporal noise (RMS of display luminance change): {reference_noise:.4g}; "
                  "the 'temporal RMS' column has it removed (two independent half references)"]  # fmt: skip
    lines += ["", "## Over the seeds", "", *summary_table(summary, len(seeds))]
    lines += ["", f"## First seed (frames {warmup}+, after {warmup} frames of history)", "", *_table(results, warmup)]
    lines += ["", "![metrics](metrics.png)", "", "![crops of the last frame](crops.png)", ""]
    if with_flip_maps:
        lines += ["![FLIP error maps of the last frame](flip.png)", ""]
    lines += ["## Parameters", ""]
    for r in results:
        lines.append(f"- {r.name}: " + (", ".join(f"{k}={v}" for k, v in r.params.items()) or "none"))
    lines += ["", "## relMSE per frame (first seed)", ""]
    lines += ["| frame | " + " | ".join(r.name for r in results) + " |", "|" + "---|" * (len(results) + 1)]
    for i in range(len(frames)):
        lines.append(f"| {i} | " + " | ".join(f"{r.per_frame['relmse'][i]:.4g}" for r in results) + " |")
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report
