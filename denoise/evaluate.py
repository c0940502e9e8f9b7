"""The denoiser evaluation script: ``python -m denoise.evaluate``.

It renders an animated scene at 1 spp with torchrt (or reads a folder of EXR frames written by
any renderer), runs each denoising method of :data:`denoise.METHODS` over the sequence in frame
order (temporal methods carry their history), and scores every frame against its reference:

- relMSE (eps 0.01, on linear HDR values), PSNR and SSIM (display values: clipped to [0, 1],
  sRGB-encoded), HDR-FLIP where ``flip-evaluator`` is installed, and the temporal error (frame-to-
  frame change of the result against that of the reference, :func:`denoise.metrics.temporal_error`);
- the time per frame of each method (wall clock, this process);
- ``--crop`` border pixels are removed from every image before scoring (the same for every
  method); no outlier trimming.

The report (``--out DIR``) is ``report.md`` (a table per method: mean over all frames and over
the frames after ``--warmup`` frames of history; a per-frame table), ``metrics.png`` (relMSE and
SSIM per frame), ``crops.png`` (noisy / each method / reference, side by side) and
``results.json`` (every number). Rendering uses only torchrt's public API
(:func:`torchrt.render_sequence`); the frames and their references are cached.

Example:
    ``python -m denoise.evaluate --scene scenes/animated_room.json --frames 16 --methods noisy,svgf --out out/e``
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from denoise.baselines import METHODS, make_method
from denoise.metrics import flip, psnr, relmse, ssim, temporal_error
from torchrt.channels import Frame, check_frame

__all__ = ["MethodResult", "evaluate", "load_exr_sequence", "main", "write_report"]

#: Metrics scored per frame; "flip" only where ``flip-evaluator`` is installed.
FRAME_METRICS = ("relmse", "psnr", "ssim", "flip")


@dataclass
class MethodResult:
    """What one method did over the sequence.

    Attributes:
        name: the method's registry name.
        per_frame: metric name -> one value per frame.
        seconds: wall-clock seconds per frame.
        temporal: the temporal error over all frames and over the frames after the warm-up.
        last: the method's output for the last frame (1,3,H,W), for the crops.
    """

    name: str
    per_frame: dict[str, list[float]] = field(default_factory=dict)
    seconds: list[float] = field(default_factory=list)
    temporal: dict[str, float] = field(default_factory=dict)
    last: torch.Tensor | None = None

    def mean(self, metric: str, start: int = 0) -> float:
        """Mean of ``metric`` over frames ``start ...`` (NaN when absent)."""
        values = self.per_frame.get(metric, [])[start:]
        return sum(values) / len(values) if values else math.nan


def _flip_available() -> bool:
    try:
        import flip_evaluator  # noqa: F401
    except ImportError:
        return False
    return True


def evaluate(
    frames: Sequence[Frame],
    references: Sequence[torch.Tensor],
    methods: Sequence[str],
    warmup: int = 8,
    crop: int = 0,
    progress: bool = True,
    method_options: dict[str, dict[str, Any]] | None = None,
) -> list[MethodResult]:
    """Run every method over ``frames`` and score each frame against ``references``.

    Args:
        frames: the noisy frames in order (each a mapping of G-buffer channels, (1,C,H,W)).
        references: one (1,3,H,W) converged colour per frame.
        methods: names from :data:`denoise.METHODS`.
        warmup: frames of history before the "after warm-up" means (the targets are stated then).
        crop: border pixels removed before scoring.
        progress: a progress bar over methods x frames.
        method_options: per method name, constructor options (e.g. ``{"oidn": {"quality": "fast"}}``).

    Raises:
        ValueError: an unknown method, mismatched counts or sizes, or a bad frame (named).
    """
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown denoising method {unknown[0]!r}; available: {', '.join(METHODS)}")
    if len(frames) != len(references) or not frames:
        raise ValueError(f"need one reference per frame; got {len(frames)} frames and {len(references)} references")
    for i, (f, r) in enumerate(zip(frames, references, strict=True)):
        _, h, w = check_frame(f, ("color",))
        if tuple(r.shape[-2:]) != (h, w) or r.shape[-3] != 3:
            raise ValueError(f"reference {i} must be (1,3,{h},{w}), got {list(r.shape)}")
    with_flip = _flip_available()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(methods) * len(frames), desc="denoise", unit="frame", leave=False)
    results = []
    for name in methods:
        method = make_method(name, **(method_options or {}).get(name, {}))
        method.reset()
        res = MethodResult(name, {m: [] for m in FRAME_METRICS if m != "flip" or with_flip})
        outputs = []
        for f, ref in zip(frames, references, strict=True):
            t0 = time.perf_counter()
            out = method(f)
            res.seconds.append(time.perf_counter() - t0)
            if not bool(torch.isfinite(out).all()):
                raise RuntimeError(f"method {name!r} produced non-finite pixels")
            outputs.append(out)
            res.per_frame["relmse"].append(relmse(out, ref, crop=crop))
            res.per_frame["psnr"].append(psnr(out, ref, crop=crop))
            res.per_frame["ssim"].append(ssim(out, ref, crop=crop))
            if with_flip:
                res.per_frame["flip"].append(flip(out, ref, crop=crop))
            if bar is not None:
                bar.update(1)
        if len(outputs) >= 2:
            res.temporal["all"] = temporal_error(outputs, references, crop=crop)
        if len(outputs) - warmup >= 2:
            res.temporal["after_warmup"] = temporal_error(outputs[warmup:], references[warmup:], crop=crop)
        res.last = outputs[-1]
        results.append(res)
    if bar is not None:
        bar.close()
    return results


def load_exr_sequence(folder: str | Path) -> tuple[list[Frame], list[torch.Tensor]]:
    """Frames ``frame_*.exr`` of ``folder`` (any renderer, the G-buffer layer names) and their references.

    References are the colour of ``folder/reference/frame_*.exr`` (same names), or of
    ``reference_*.exr`` files beside the frames.

    Raises:
        FileNotFoundError: no frames, or a frame without a reference (named).
    """
    import OpenEXR  # noqa: F401  (a clear ImportError before anything else)

    from torchrt.io import read_exr  # the EXR layer contract; any renderer's files read the same way

    folder = Path(folder)
    files = sorted(folder.glob("frame_*.exr"))
    if not files:
        raise FileNotFoundError(f"{folder}: no frame_*.exr files")
    frames, refs = [], []
    for f in files:
        ref = folder / "reference" / f.name
        if not ref.is_file():
            ref = folder / f.name.replace("frame_", "reference_")
        if not ref.is_file():
            raise FileNotFoundError(f"{f}: no reference ({folder / 'reference' / f.name} or {ref})")
        frames.append(dict(read_exr(f)))
        refs.append(read_exr(ref)["color"])
    return frames, refs


def render_frames_and_references(
    scene: str, frames: int, spp: int, reference_spp: int, cache_dir: Path, resolution: tuple[int, int] | None,
    backend: Any = "local", progress: bool = True, **render_kwargs: Any,
) -> tuple[list[Frame], list[torch.Tensor]]:  # fmt: skip
    """Render (or read from the cache) ``frames`` frames of ``scene`` and their references with torchrt."""
    import torchrt

    overrides = {"resolution": list(resolution)} if resolution else {}
    folder = cache_dir / f"{Path(scene).stem}-{spp}spp"
    if resolution:
        folder = folder.with_name(folder.name + f"-{resolution[0]}x{resolution[1]}")
    seq = torchrt.render_sequence(scene, range(frames), spp, reference_spp=reference_spp, out_dir=folder,
                                  cache_dir=cache_dir, backend=backend, overrides=overrides, progress=progress,
                                  **render_kwargs)  # fmt: skip
    assert seq.references is not None
    return [dict(o.items()) for o in seq.outputs], seq.references


def _table(results: Sequence[MethodResult], warmup: int) -> list[str]:
    metrics = [m for m in FRAME_METRICS if results and m in results[0].per_frame]
    head = ["method", *(f"{m} (all)" for m in metrics), *(f"{m} (after {warmup})" for m in metrics),
            "temporal (all)", f"temporal (after {warmup})", "s/frame"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        cells = [r.name, *(f"{r.mean(m):.4g}" for m in metrics), *(f"{r.mean(m, warmup):.4g}" for m in metrics),
                 f"{r.temporal.get('all', math.nan):.4g}", f"{r.temporal.get('after_warmup', math.nan):.4g}",
                 f"{sum(r.seconds) / max(len(r.seconds), 1):.3f}"]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _display(x: torch.Tensor) -> torch.Tensor:
    """(H,W,3) display image: clip to [0, 1], sRGB gamma (approximate)."""
    return x[0].permute(1, 2, 0).clamp(0, 1) ** (1 / 2.2)


def write_report(
    out_dir: str | Path, results: Sequence[MethodResult], frames: Sequence[Frame], references: Sequence[torch.Tensor],
    warmup: int, setup: dict[str, Any],
) -> Path:  # fmt: skip
    """Write ``report.md``, ``results.json``, ``metrics.png`` and ``crops.png`` into ``out_dir``; returns the report."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data = {
        "setup": setup,
        "methods": {r.name: {"per_frame": r.per_frame, "seconds": r.seconds, "temporal": r.temporal,
                             "mean": {m: r.mean(m) for m in r.per_frame},
                             "mean_after_warmup": {m: r.mean(m, warmup) for m in r.per_frame}} for r in results},
    }  # fmt: skip
    (out / "results.json").write_text(json.dumps(data, indent=1, default=float))
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for r in results:
        ax[0].semilogy(r.per_frame["relmse"], label=r.name)
        ax[1].plot(r.per_frame["ssim"], label=r.name)
    ax[0].set_title("relMSE per frame (eps 0.01)")
    ax[1].set_title("SSIM per frame (sRGB, clipped)")
    for a in ax:
        a.axvline(warmup, color="grey", lw=0.5)
        a.set_xlabel("frame")
    ax[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "metrics.png", dpi=100)
    plt.close(fig)
    panels = [("noisy", frames[-1]["color"])] + [(r.name, r.last) for r in results if r.last is not None]
    panels.append(("reference", references[-1]))
    h, w = references[-1].shape[-2:]
    ch, cw = min(h, 96), min(w, 128)
    y0, x0 = (h - ch) // 2, (w - cw) // 2
    fig, ax = plt.subplots(1, len(panels), figsize=(2.6 * len(panels), 2.6 * ch / cw + 0.4))
    for a, (name, img) in zip(ax, panels, strict=True):
        a.imshow(_display(img[..., y0 : y0 + ch, x0 : x0 + cw].float()).numpy())
        a.set_title(name, fontsize=9)
        a.set_xticks([])
        a.set_yticks([])
    fig.tight_layout()
    fig.savefig(out / "crops.png", dpi=100)
    plt.close(fig)
    lines = ["# Denoiser evaluation", ""]
    lines += [f"- {k}: {v}" for k, v in setup.items()]
    lines += ["", f"Means over all frames and over frames {warmup}+ (after {warmup} frames of history).", ""]
    lines += _table(results, warmup)
    lines += ["", "![metrics](metrics.png)", "", "![crops of the last frame](crops.png)", "", "## relMSE per frame", ""]
    lines += ["| frame | " + " | ".join(r.name for r in results) + " |", "|" + "---|" * (len(results) + 1)]
    for i in range(len(frames)):
        lines.append(f"| {i} | " + " | ".join(f"{r.per_frame['relmse'][i]:.4g}" for r in results) + " |")
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m denoise.evaluate", description=__doc__.split("\n\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--scene", help="an animated torchrt scene file (rendered, then cached)")
    src.add_argument("--exr-dir", type=Path, help="a folder of frame_*.exr with reference/frame_*.exr")
    ap.add_argument("--frames", type=int, default=16, help="frames to render (--scene)")
    ap.add_argument("--spp", type=int, default=1, help="samples per pixel of the noisy frames")
    ap.add_argument("--reference-spp", type=int, default=256, help="samples per pixel of the references")
    ap.add_argument("--resolution", help="WIDTHxHEIGHT (default: the scene's)")
    ap.add_argument("--max-depth", type=int, help="path tracer depth (default: the scene's)")
    ap.add_argument("--methods", default="noisy,temporal,atrous,bilateral,svgf",
                    help=f"comma-separated, from: {', '.join(METHODS)}")  # fmt: skip
    ap.add_argument("--warmup", type=int, default=8, help="frames of history before the 'after' means")
    ap.add_argument("--crop", type=int, default=0, help="border pixels left out of every metric")
    ap.add_argument("--out", type=Path, required=True, help="report folder")
    ap.add_argument("--cache-dir", type=Path, default=Path.home() / ".cache" / "torchrt" / "evaluate")
    ap.add_argument("--backend", default="local", choices=("local", "ray"), help="where frames and methods run")
    ap.add_argument("--ray-address", help="a running Ray cluster (default: RAY_ADDRESS, else a local one)")
    return ap.parse_args(argv)


def _resolution(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--resolution {text!r}: expected WIDTHxHEIGHT") from None
    if w < 1 or h < 1:
        raise ValueError(f"--resolution {text!r}: both sizes must be >= 1")
    return w, h


def _run_methods(
    backend: Any, frames: list[Frame], refs: list[torch.Tensor], methods: list[str], warmup: int, crop: int
) -> list[MethodResult]:
    """Each method is an evaluation cell; on Ray the frames go to the object store once."""
    if backend == "local":
        return evaluate(frames, refs, methods, warmup, crop)

    def cell(shared: tuple[list[Frame], list[torch.Tensor]], name: str) -> MethodResult:
        return evaluate(shared[0], shared[1], [name], warmup, crop, progress=False)[0]

    return backend.map(cell, methods, shared=(frames, refs), desc="methods")


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status (2 for bad input, with the reason on stderr)."""
    args = _parse(argv)
    try:
        methods = [m.strip() for m in args.methods.split(",") if m.strip()]
        unknown = [m for m in methods if m not in METHODS]
        if unknown or not methods:
            raise ValueError(f"--methods: unknown {unknown[0] if unknown else '(none)'!r}; "
                             f"available: {', '.join(METHODS)}")  # fmt: skip
        backend: Any = "local"
        if args.backend == "ray":
            from torchrt.execution import get_backend

            backend = get_backend("ray", address=args.ray_address)
        elif args.ray_address:
            raise ValueError("--ray-address needs --backend ray")
        t0 = time.perf_counter()
        if args.scene:
            kw = {"max_depth": args.max_depth} if args.max_depth is not None else {}
            frames, refs = render_frames_and_references(
                args.scene, args.frames, args.spp, args.reference_spp, args.cache_dir, _resolution(args.resolution),
                backend=backend, **kw,
            )  # fmt: skip
        else:
            frames, refs = load_exr_sequence(args.exr_dir)
        t_render = time.perf_counter() - t0
        results = _run_methods(backend, frames, refs, methods, args.warmup, args.crop)
        if not isinstance(backend, str):
            backend.close()
    except (ValueError, FileNotFoundError, ImportError) as exc:
        print(f"denoise.evaluate: error: {exc}", file=sys.stderr)
        return 2
    h, w = refs[0].shape[-2:]
    setup = {"source": args.scene or str(args.exr_dir), "frames": len(frames), "resolution": f"{w}x{h}",
             "spp": args.spp, "reference_spp": args.reference_spp if args.scene else "given",
             "crop": args.crop, "relmse_eps": 0.01, "outliers": "none trimmed",
             "render_or_load_seconds": round(t_render, 2), "torch": torch.__version__}  # fmt: skip
    report = write_report(args.out, results, frames, refs, args.warmup, setup)
    print("\n".join(_table(results, args.warmup)))
    print(f"report: {report}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
