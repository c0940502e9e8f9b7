"""The denoiser evaluation script: ``python -m denoise.evaluate``.

It renders an animated scene at 1 spp with torchrt (or reads a folder of EXR frames written by
any renderer), runs each denoising method of :data:`denoise.METHODS` over the sequence in frame
order (temporal methods carry their history), and scores every frame against its reference:

- relMSE (eps 0.01, on linear HDR values), PSNR and SSIM (display values: clipped to [0, 1],
  sRGB-encoded), HDR-FLIP where ``flip-evaluator`` is installed;
- the temporal error: :func:`denoise.metrics.temporal_error` (mean absolute, against the noisy
  reference change) and, where the reference comes as two independent halves (a rendered scene),
  :func:`denoise.metrics.temporal_rms`, whose cross product of the two halves removes the
  references' own frame-to-frame noise (the floor of the first is reported beside it);
- "lag": relMSE over the pixels of the animated shapes (``--track``; by default every shape the
  scene's animation moves), where a history that lags behind the motion shows;
- the time per frame of each method (wall clock, this process);
- ``--crop`` border pixels are removed from every image before scoring (the same for every
  method); no outlier trimming.

With ``--seeds 0,1,2`` the noisy frames are rendered once per seed (the references are shared)
and every table gives the mean and the spread (sample standard deviation) over the seeds.
Optional dependencies (``pyoidn`` for the OIDN methods, ``flip-evaluator`` for FLIP) are checked
before anything is rendered.

The report (``--out DIR``, written by :mod:`denoise.report`): ``report.md`` (the parameters of every
method, tables over the seeds, a per-frame table), ``metrics.png`` (every metric per frame), ``crops.png`` (every method
side by side on the last frame: the image centre and the tracked object), ``flip.png`` (FLIP error
maps of the last frame), ``results.json`` (every number), and ``images/<method>/frame_*.exr`` and
``.png`` (the first seed's denoised sequence). Rendering uses only torchrt's public API
(:func:`torchrt.render_sequence`); frames and references are cached under ``--cache-dir`` in
folders keyed by the scene file's content and every option that changes them.

``--exr-dir`` reads ``frame_*.exr`` with ``reference/frame_*.exr`` (or ``reference_*.exr``) in
torchrt's layer names, or pbrt-v4's and Mitsuba 3's (:data:`LAYER_ALIASES`); without motion
vectors the temporal methods reproject with zero motion, with a warning.

Example:
    ``python -m denoise.evaluate --scene scenes/animated_room.json --frames 16 --methods noisy,svgf --out out/e``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from denoise.baselines import METHODS, make_method
from denoise.metrics import (
    flip,
    flip_available,
    psnr,
    reference_temporal_noise,
    relmse,
    ssim,
    temporal_error,
    temporal_rms,
)
from denoise.results import FRAME_METRICS, MethodResult, summarize
from torchrt.channels import Frame, check_frame

__all__ = ["LAYER_ALIASES", "evaluate", "load_exr_sequence", "main", "method_parameters"]

#: Methods that need ``pyoidn``.
OIDN_METHODS = ("oidn", "temporal_oidn")
#: Other renderers' EXR layer names -> torchrt's channel names (``--exr-dir``): pbrt-v4's ``gbuffer`` film
#: (``Albedo``, ``Ns``: shading normal, ``P``: camera-space position, whose z is the depth) and Mitsuba 3's
#: ``aov`` integrator with its usual names (``albedo``, ``sh_normal`` or ``nn``, ``depth`` or ``dd``, ``position``).
LAYER_ALIASES = {
    "Albedo": "albedo", "Ns": "normal", "N": "normal", "P": "position", "Variance": "variance",
    "sh_normal": "normal", "nn": "normal", "dd": "depth", "sh": "normal",
}  # fmt: skip


def method_parameters(method: object) -> dict[str, Any]:
    """A method's parameters: its dataclass ``params`` field by field, and its other plain attributes."""
    out: dict[str, Any] = {}
    for key, value in vars(method).items():
        if key.startswith("_"):
            continue
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            out.update({f"{key}.{k}": v for k, v in dataclasses.asdict(value).items()})
        elif isinstance(value, bool | int | float | str) or value is None:
            out[key] = value
        elif hasattr(value, "name") and hasattr(value, "reset"):  # a method inside a method (OIDN in temporal_oidn)
            out.update({f"{key}.{k}": v for k, v in method_parameters(value).items()})
    return out


def _masked_relmse(x: torch.Tensor, ref: torch.Tensor, mask: torch.Tensor, eps: float = 0.01) -> float:
    """RelMSE over the pixels of ``mask`` ((1,1,H,W) bool); NaN where the mask is empty."""
    if not bool(mask.any()):
        return math.nan
    err = ((x - ref) ** 2 / (ref**2 + eps)).mean(1, keepdim=True)
    return float(err[mask].mean())


def evaluate(
    frames: Sequence[Frame],
    references: Sequence[torch.Tensor],
    methods: Sequence[str],
    warmup: int = 8,
    crop: int = 0,
    progress: bool = True,
    method_options: dict[str, dict[str, Any]] | None = None,
    reference_halves: Sequence[tuple[torch.Tensor, torch.Tensor]] | None = None,
    track_masks: Sequence[torch.Tensor] | None = None,
    keep_outputs: bool = False,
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
        reference_halves: per frame, two independent half references (for :func:`temporal_rms`).
        track_masks: per frame, (1,1,H,W) bool pixels of the moving objects (the "lag" metric).
        keep_outputs: keep every output frame in the results (for the image sequences).

    Raises:
        ValueError: an unknown method, mismatched counts or sizes, or a bad frame (named).
    """
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown denoising method {unknown[0]!r}; available: {', '.join(METHODS)}")
    if len(frames) != len(references) or not frames:
        raise ValueError(f"need one reference per frame; got {len(frames)} frames and {len(references)} references")
    for extra, what in ((reference_halves, "reference halves"), (track_masks, "track masks")):
        if extra is not None and len(extra) != len(frames):
            raise ValueError(f"need one entry of {what} per frame; got {len(extra)} for {len(frames)} frames")
    for i, (f, r) in enumerate(zip(frames, references, strict=True)):
        _, h, w = check_frame(f, ("color",))
        if tuple(r.shape[-2:]) != (h, w) or r.shape[-3] != 3:
            raise ValueError(f"reference {i} must be (1,3,{h},{w}), got {list(r.shape)}")
    with_flip = flip_available()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(methods) * len(frames), desc="denoise", unit="frame", leave=False)
    results = []
    for name in methods:
        method = make_method(name, **(method_options or {}).get(name, {}))
        method.reset()
        metrics = [m for m in FRAME_METRICS if (m != "flip" or with_flip) and (m != "lag" or track_masks is not None)]
        res = MethodResult(name, {m: [] for m in metrics}, params=method_parameters(method))
        outputs = []
        for i, (f, ref) in enumerate(zip(frames, references, strict=True)):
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
            if track_masks is not None:
                res.per_frame["lag"].append(_masked_relmse(out, ref, track_masks[i]))
            if bar is not None:
                bar.update(1)
        if len(outputs) >= 2:
            res.temporal["all"] = temporal_error(outputs, references, crop=crop)
        if len(outputs) - warmup >= 2:
            res.temporal["after_warmup"] = temporal_error(outputs[warmup:], references[warmup:], crop=crop)
        if reference_halves is not None:
            a, b = [h[0] for h in reference_halves], [h[1] for h in reference_halves]
            if len(outputs) >= 2:
                res.temporal["rms_all"] = temporal_rms(outputs, a, b, crop=crop)
            if len(outputs) - warmup >= 2:
                res.temporal["rms_after_warmup"] = temporal_rms(outputs[warmup:], a[warmup:], b[warmup:], crop=crop)
        res.last = outputs[-1]
        res.outputs = outputs if keep_outputs else None
        results.append(res)
    if bar is not None:
        bar.close()
    return results


def _canonical(name: str) -> str | None:
    """Torchrt's channel name for an EXR layer of torchrt, pbrt-v4 or Mitsuba 3 (None: not a G-buffer layer)."""
    from torchrt.channels import CHANNELS

    if name in CHANNELS:
        return name
    return LAYER_ALIASES.get(name)


def load_exr_sequence(folder: str | Path) -> tuple[list[Frame], list[torch.Tensor]]:
    """Frames ``frame_*.exr`` of ``folder`` (torchrt's, pbrt-v4's or Mitsuba 3's layer names) and their references.

    References are the colour of ``folder/reference/frame_*.exr`` (same names), or of ``reference_*.exr`` files
    beside the frames. Layers are renamed by :data:`LAYER_ALIASES`; pbrt-v4's camera-space ``P`` gives the depth
    (its z) where there is no depth layer. Frames without ``motion`` warn once: the temporal methods then
    reproject with zero motion.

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
        layers = read_exr(f)
        frame: dict[str, torch.Tensor] = {}
        for name, tensor in layers.items():
            canonical = _canonical(name)
            if canonical is not None and canonical not in frame:
                frame[canonical] = tensor
        if "depth" not in frame and "position" in frame and "P" in layers:
            frame["depth"] = frame["position"][:, 2:3].abs()
        frames.append(frame)
        refs.append(read_exr(ref)["color"])
    if not all("motion" in f for f in frames):
        warnings.warn(f"{folder}: frames without a 'motion' layer: the temporal methods reproject with zero motion",
                      stacklevel=2)  # fmt: skip
    return frames, refs


def _frames_key(scene: str, spp: int, resolution: tuple[int, int] | None, seed: int, options: dict[str, Any]) -> str:
    """The cache folder's key of a rendered sequence: the scene file's content and every option that changes it."""
    import hashlib

    content = hashlib.sha256(Path(scene).read_bytes()).hexdigest()
    key = [content, spp, list(resolution) if resolution else None, seed, options]
    return hashlib.sha256(json.dumps(key, sort_keys=True, default=repr).encode()).hexdigest()[:12]


def render_frames_and_references(
    scene: str, frames: int, spp: int, reference_spp: int, cache_dir: Path, resolution: tuple[int, int] | None,
    backend: Any = "local", progress: bool = True, seed: int = 0, **render_kwargs: Any,
) -> tuple[list[Frame], list[torch.Tensor], list[tuple[torch.Tensor, torch.Tensor]]]:  # fmt: skip
    """Render (or read from the cache) ``frames`` frames of ``scene`` with ``seed``, and their references.

    The references are shared by all seeds and come as two independent halves; returns
    ``(frames, references, halves)``.
    """
    import torchrt
    from torchrt.execution import REFERENCE_SEED_OFFSET

    overrides = {"resolution": list(resolution)} if resolution else {}
    key = _frames_key(scene, spp, resolution, seed, render_kwargs)
    folder = cache_dir / f"{Path(scene).stem}-{spp}spp-seed{seed}-{key}"
    seq = torchrt.render_sequence(scene, range(frames), spp, reference_spp=reference_spp, out_dir=folder,
                                  cache_dir=cache_dir, backend=backend, overrides=overrides, progress=progress,
                                  seed=seed, reference_seed=REFERENCE_SEED_OFFSET, reference_halves=True,
                                  **render_kwargs)  # fmt: skip
    assert seq.references is not None and seq.reference_halves is not None
    return [dict(o.items()) for o in seq.outputs], seq.references, seq.reference_halves


def track_masks_for(
    scene: str, frames: Sequence[Frame], names: Sequence[str] | None
) -> tuple[list[torch.Tensor], list[str]]:
    """Per frame, the pixels whose first hit is one of the shapes ``names`` (default: the animated shapes)."""
    import torchrt

    s = torchrt.load_scene(scene)
    shape_names = s.shape_names
    if names is None:
        import tomllib

        text = Path(scene).read_text()
        desc = json.loads(text) if scene.endswith(".json") else tomllib.loads(text) if scene.endswith(".toml") else {}
        names = list((desc.get("animation") or {}).get("shapes", {}))
    missing = [n for n in names if n not in shape_names]
    if missing:
        raise ValueError(f"--track: no shape named {missing[0]!r} in {scene}; shapes: {', '.join(shape_names)}")
    ids = torch.tensor([shape_names.index(n) for n in names], dtype=torch.float32)
    masks = []
    for f in frames:
        mid = f.get("mesh_id")
        masks.append(torch.zeros_like(f["color"][:, :1], dtype=torch.bool) if mid is None or not len(ids)
                     else torch.isin(mid.float(), ids))  # fmt: skip
    return masks, list(names)


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m denoise.evaluate", description=__doc__.split("\n\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--scene", help="an animated torchrt scene file (rendered, then cached)")
    src.add_argument("--exr-dir", type=Path, help="a folder of frame_*.exr with reference/frame_*.exr")
    ap.add_argument("--frames", type=int, default=16, help="frames to render (--scene)")
    ap.add_argument("--spp", type=int, default=1, help="samples per pixel of the noisy frames")
    ap.add_argument("--reference-spp", type=int, default=256,
                    help="samples per pixel of the references (rendered as two independent halves)")  # fmt: skip
    ap.add_argument("--seeds", default="0", help="comma-separated seeds of the noisy frames (references shared)")
    ap.add_argument("--resolution", help="WIDTHxHEIGHT (default: the scene's)")
    ap.add_argument("--max-depth", type=int, help="path tracer depth (default: the scene's)")
    ap.add_argument("--methods", default="noisy,temporal,atrous,bilateral,svgf",
                    help=f"comma-separated, from: {', '.join(METHODS)}")  # fmt: skip
    ap.add_argument("--track", help="comma-separated shape names for the lag metric (default: the animated shapes)")
    ap.add_argument("--warmup", type=int, default=8, help="frames of history before the 'after' means")
    ap.add_argument("--crop", type=int, default=0, help="border pixels left out of every metric")
    ap.add_argument("--no-images", action="store_true", help="skip the EXR and PNG sequences of every method")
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


def _seeds(text: str) -> list[int]:
    try:
        seeds = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"--seeds {text!r}: expected comma-separated integers") from None
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise ValueError(f"--seeds {text!r}: expected distinct integers >= 0")
    return seeds


def check_dependencies(methods: Sequence[str]) -> None:
    """Refuse, before anything is rendered, methods whose optional dependency is missing; warn about FLIP."""
    if any(m in OIDN_METHODS for m in methods):
        try:
            import pyoidn  # noqa: F401
        except ImportError:
            needing = ", ".join(m for m in methods if m in OIDN_METHODS)
            raise ImportError(f"--methods {needing} need Intel Open Image Denoise: pip install 'torchrt[oidn]' "
                              "(or leave those methods out)") from None  # fmt: skip
    if not flip_available():
        warnings.warn("flip-evaluator is not installed: no HDR-FLIP column (pip install 'torchrt[oidn]')", stacklevel=2)


def _run_methods(
    backend: Any, frames: list[Frame], refs: list[torch.Tensor], methods: list[str], warmup: int, crop: int,
    halves: list[tuple[torch.Tensor, torch.Tensor]] | None = None, masks: list[torch.Tensor] | None = None,
    keep_outputs: bool = False,
) -> list[MethodResult]:  # fmt: skip
    """Each method is an evaluation cell; on Ray the frames go to the object store once."""
    if backend == "local":
        return evaluate(frames, refs, methods, warmup, crop, reference_halves=halves, track_masks=masks,
                        keep_outputs=keep_outputs)  # fmt: skip

    def cell(shared: tuple[Any, ...], name: str) -> MethodResult:
        f, r, hv, mk = shared
        return evaluate(f, r, [name], warmup, crop, progress=False, reference_halves=hv, track_masks=mk,
                        keep_outputs=keep_outputs)[0]  # fmt: skip

    return backend.map(cell, methods, shared=(frames, refs, halves, masks), desc="methods")


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status (2 for bad input, with the reason on stderr)."""
    args = _parse(argv)
    try:
        methods = [m.strip() for m in args.methods.split(",") if m.strip()]
        unknown = [m for m in methods if m not in METHODS]
        if unknown or not methods:
            raise ValueError(f"--methods: unknown {unknown[0] if unknown else '(none)'!r}; "
                             f"available: {', '.join(METHODS)}")  # fmt: skip
        seeds = _seeds(args.seeds)
        if args.exr_dir is not None and len(seeds) > 1:
            raise ValueError("--seeds: an --exr-dir sequence has one noise realisation; give one seed")
        check_dependencies(methods)
        backend: Any = "local"
        if args.backend == "ray":
            from torchrt.execution import get_backend

            backend = get_backend("ray", address=args.ray_address)
        elif args.ray_address:
            raise ValueError("--ray-address needs --backend ray")
        t0 = time.perf_counter()
        per_seed, masks, tracked, noise = [], None, [], None
        first: tuple[list[Frame], list[torch.Tensor]] | None = None
        for k, seed in enumerate(seeds):
            halves = None
            if args.scene:
                kw = {"max_depth": args.max_depth} if args.max_depth is not None else {}
                frames, refs, halves = render_frames_and_references(
                    args.scene, args.frames, args.spp, args.reference_spp, args.cache_dir,
                    _resolution(args.resolution), backend=backend, seed=seed, **kw,
                )  # fmt: skip
                names = [n.strip() for n in args.track.split(",")] if args.track else None
                masks, tracked = track_masks_for(args.scene, frames, names)
                if noise is None and len(halves) - args.warmup >= 2:
                    noise = reference_temporal_noise([h[0] for h in halves][args.warmup:],
                                                     [h[1] for h in halves][args.warmup:], args.crop)  # fmt: skip
            else:
                frames, refs = load_exr_sequence(args.exr_dir)
            per_seed.append(_run_methods(backend, frames, refs, methods, args.warmup, args.crop, halves, masks,
                                         keep_outputs=k == 0 and not args.no_images))  # fmt: skip
            if first is None:
                first = (frames, refs)
        t_total = time.perf_counter() - t0
        if not isinstance(backend, str):
            backend.close()
    except (ValueError, FileNotFoundError, ImportError) as exc:
        print(f"denoise.evaluate: error: {exc}", file=sys.stderr)
        return 2
    assert first is not None
    frames, refs = first
    h, w = refs[0].shape[-2:]
    setup = {"source": args.scene or str(args.exr_dir), "frames": len(frames), "resolution": f"{w}x{h}",
             "spp": args.spp, "reference_spp": f"{args.reference_spp} (two halves)" if args.scene else "given",
             "seeds": ",".join(map(str, seeds)), "tracked shapes": ", ".join(tracked) or "none",
             "crop": args.crop, "relmse_eps": 0.01, "outliers": "none trimmed",
             "render_and_denoise_seconds": round(t_total, 2), "torch": torch.__version__,
             "threads": torch.get_num_threads()}  # fmt: skip
    final_masks = masks if args.scene else None
    from denoise.report import summary_table, write_report

    report = write_report(args.out, per_seed[0], frames, refs, args.warmup, setup, per_seed, final_masks, noise)
    print("\n".join(summary_table(summarize(per_seed, args.warmup), len(seeds))))
    print(f"report: {report}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
