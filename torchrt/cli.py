"""``torchrt`` command line: ``render`` and ``info``."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any

__all__ = ["main"]

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")
SCENE_SUFFIXES = (".json", ".toml", ".xml")


def _parse_set(items: list[str]) -> dict[str, Any]:
    """``key.path=value`` pairs; values are JSON when they parse as JSON, else strings."""
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--set {item!r}: expected key.path=value")
        key, text = item.split("=", 1)
        try:
            out[key.strip()] = json.loads(text)
        except json.JSONDecodeError:
            out[key.strip()] = text
    return out


def _parse_resolution(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--resolution {text!r}: expected WIDTHxHEIGHT, e.g. 512x384") from None
    return w, h


def _load(scene_arg: str, resolution: tuple[int, int] | None, overrides: dict[str, Any], device: str, frame: int = 0):
    from torchrt.scene.builtin import builtin_names, load_builtin
    from torchrt.scene.demo import demo_scene, mesh_scene
    from torchrt.scene.loader import load_scene
    from torchrt.scene.scene import SceneError

    w, h = resolution or (512, 384)
    if scene_arg == "demo":
        if overrides:
            raise ValueError("--set applies to scene files, not to the built-in demo")
        return demo_scene(w, h, device)
    name, _, count = scene_arg.partition(":")
    if name in builtin_names() and not Path(scene_arg).exists():
        if resolution is not None:
            overrides = {**overrides, "resolution": resolution}
        if count:
            overrides = {**overrides, "count": int(count)}
        return load_builtin(name, frame=frame, device=device, **overrides)
    path = Path(scene_arg)
    suffix = path.suffix.lower()
    if suffix in MESH_SUFFIXES:
        return mesh_scene(path, w, h, device)
    if suffix in SCENE_SUFFIXES:
        if resolution is not None:
            overrides = {**overrides, "resolution": resolution}
        return load_scene(path, frame=frame, device=device, **overrides)
    raise SceneError(
        f"{scene_arg}: not a scene torchrt can load; use 'demo', a built-in scene ({', '.join(builtin_names())}), "
        f"a scene file ({' '.join(SCENE_SUFFIXES)}) or a mesh file ({' '.join(MESH_SUFFIXES)})"
    )


def _parse_frames(text: str, count: int, where: str) -> range:
    """``a:b`` (b exclusive), ``a:`` (to the end) or ``n`` (one frame) within ``[0, count)``."""
    try:
        if ":" in text:
            a, b = text.split(":", 1)
            frames = range(int(a or 0), int(b) if b else count)
        else:
            frames = range(int(text), int(text) + 1)
    except ValueError:
        raise ValueError(f"--frames {text!r}: expected A:B, A: or N (integers)") from None
    if not frames or frames.start < 0 or frames.stop > count:
        raise ValueError(f"--frames {text!r}: {where} has frames [0, {count}); got [{frames.start}, {frames.stop})")
    return frames


def _render_frames(args: argparse.Namespace, scene: Any, spp: int, integrator: str, seed: int, options: dict) -> int:
    """``torchrt render SCENE --frames a:b -o DIR``: one EXR per frame, on this process or on Ray."""
    from torchrt.execution import get_backend
    from torchrt.execution.sequence import render_sequence

    if Path(args.scene).suffix.lower() not in SCENE_SUFFIXES:
        raise ValueError(f"--frames needs a scene file ({' '.join(SCENE_SUFFIXES)}), got {args.scene!r}")
    frames = _parse_frames(args.frames, int(getattr(scene, "frames", 1)), args.scene)
    out_dir = args.output
    if out_dir is None or out_dir.suffix:
        raise ValueError("--frames writes frame_0000.exr ... into a folder: give -o DIR (without a suffix)")
    if args.adaptive or args.checkpoint or args.resume:
        raise ValueError("--frames renders uniform frames: --adaptive, --checkpoint and --resume are not available")
    resolution = _parse_resolution(args.resolution)
    overrides = {**_parse_set(args.set), **({"resolution": list(resolution)} if resolution else {})}
    t0 = time.perf_counter()
    if args.backend == "local" and args.ray_address:
        raise ValueError("--ray-address needs --backend ray")
    backend = get_backend(args.backend, address=args.ray_address) if args.backend == "ray" else "local"
    try:
        render_sequence(args.scene, frames, spp, out_dir=out_dir, backend=backend, overrides=overrides,
                        integrator=integrator, sampler=args.sampler, seed=seed, clamp=args.clamp,
                        **options)  # fmt: skip
    finally:
        if not isinstance(backend, str):
            backend.close()
    elapsed = time.perf_counter() - t0
    print(f"{len(frames)} frames, {spp} spp, {integrator}, {args.backend}: {elapsed:.2f} s -> {out_dir}/frame_*.exr")
    return 0


def _render(args: argparse.Namespace) -> int:

    from torchrt.integrators import integrator_names
    from torchrt.rendering import render

    out_path: Path | None = args.output
    if out_path and args.frames is None and out_path.suffix.lower() not in (".png", ".exr"):
        raise ValueError(f"{out_path}: output must be .exr or .png")
    scene = _load(args.scene, _parse_resolution(args.resolution), _parse_set(args.set), args.device, args.frame)
    opts = getattr(scene, "render_options", {}) or {}
    spp = args.spp or opts.get("spp", 4)
    integrator = args.integrator or opts.get("integrator", "eyelight")
    if integrator not in integrator_names():
        warnings.warn(
            f"{args.scene}: integrator {integrator!r} does not exist in this version; rendering with 'eyelight'",
            stacklevel=1,
        )
        integrator = "eyelight"
    seed = args.seed if args.seed is not None else opts.get("seed", 0)
    from torchrt.sampling.samplers import resolve_sampler

    args.sampler = resolve_sampler(args.sampler, scene)  # what the EXR metadata and the summary name
    t0 = time.perf_counter()
    if args.accel is not None:
        os.environ["TORCHRT_ACCEL"] = args.accel  # scenes that frames and passes load in this process too
        scene.use_accel(args.accel)
    scene.build()
    options = {}
    if integrator in ("path", "direct"):
        chosen = {
            "light_sampler": args.light_sampler, "sphere_sampling": args.sphere_sampling, "strategy": args.strategy,
        }  # fmt: skip
        if integrator == "path":
            chosen["max_depth"] = args.max_depth
        options = {k: v for k, v in chosen.items() if v is not None}
    if args.frames is not None:
        return _render_frames(args, scene, spp, integrator, seed, options)
    from torchrt.film.adaptive import AdaptiveOptions
    from torchrt.rendering import RenderInterrupted

    adaptive = None
    if args.adaptive == "quality":
        adaptive = AdaptiveOptions("quality", target=args.target, min_spp=min(4, args.max_spp), max_spp=args.max_spp)
    elif args.adaptive == "budget":
        adaptive = AdaptiveOptions("budget", min_spp=max(2, min(4, int(spp))))
    checkpoint = args.checkpoint or args.resume
    try:
        out = render(
            scene, spp=spp, integrator=integrator, sampler=args.sampler, seed=seed, frame=args.frame, progress=True,
            adaptive=adaptive, clamp=args.clamp, checkpoint=checkpoint, resume=args.resume, **options,
        )  # fmt: skip
    except RenderInterrupted as stop:
        out = stop.partial
        where = f"; resume with --resume {stop.checkpoint}" if stop.checkpoint else " (no --checkpoint given)"
        print(f"interrupted: writing the partial image{where}", file=sys.stderr)
        _write_outputs(args, out, spp, seed, integrator)
        return 130
    elapsed = time.perf_counter() - t0
    written = _write_outputs(args, out, spp, seed, integrator)
    cam = scene.camera
    rate = float(out["spp"].sum()) / max(elapsed, 1e-9)
    where = ", ".join(str(p) for p in written) or "nothing written (give -o or --png)"
    print(
        f"{cam.width}x{cam.height}, {spp} spp, {integrator}, {args.sampler} sampler, rays: {scene.accel}: "
        f"{elapsed:.2f} s "
        f"({rate:,.0f} samples/s) -> {where}"
    )
    return 0


def _write_outputs(args: argparse.Namespace, out: Any, spp: int, seed: int, integrator: str) -> list[Path]:
    """Write the EXR and PNG outputs the command line asked for; returns the paths written."""
    import torch

    from torchrt.io.png import write_png

    out_path: Path | None = args.output
    color = out["color"]
    if not bool(torch.isfinite(color).all()):
        raise RuntimeError("the render produced non-finite pixels; refusing to write them")
    written = []
    if out_path and out_path.suffix.lower() == ".exr":
        from torchrt.io.exr import write_exr

        meta = {"spp": int(spp), "seed": str(seed), "integrator": integrator, "sampler": str(args.sampler)}
        meta["scene"] = str(args.scene)
        written.append(write_exr(out_path, out, metadata=meta))
    elif out_path:
        written.append(write_png(out_path, color))
    if args.png:
        if args.png_channel == "color":
            written.append(write_png(args.png, color, exposure=args.exposure))
        elif args.png_channel not in out:
            raise ValueError(f"--png-channel {args.png_channel!r}: the render has {', '.join(out)}")
        elif out[args.png_channel].shape[1] == 1:
            from torchrt.io.png import false_color

            fc = false_color(out[args.png_channel], log=args.png_channel == "variance")
            written.append(write_png(args.png, fc, srgb=False))
        else:
            written.append(write_png(args.png, out[args.png_channel], exposure=args.exposure))
    return written


def _info(args: argparse.Namespace) -> int:
    scene = _load(args.scene, None, _parse_set(args.set), "cpu")
    if args.accel is not None:
        scene.use_accel(args.accel)
    scene.build()
    bvh = scene.bvh
    lo, hi = (b.tolist() for b in scene.bounds())
    print(f"{scene}")
    print(f"bounds: [{', '.join(f'{v:.4g}' for v in lo)}] to [{', '.join(f'{v:.4g}' for v in hi)}]")
    for i, name in enumerate(scene.shape_names):
        mat = scene.materials[i] if i < len(scene.materials) else None
        emit = scene.shape_emitters[i] if i < len(scene.shape_emitters) else None
        extra = f", emits {emit.params['radiance'].tolist()}" if emit is not None else ""
        print(f"  shape {i}: {name}: material {mat.type if mat is not None else '(none)'}{extra}")
    for e in getattr(scene, "emitters", []):
        print(f"  emitter: {e.type}")
    if getattr(scene, "render_options", None):
        print(f"render: {scene.render_options}")
    cam = scene.camera
    if cam is not None:
        if hasattr(cam, "fov"):
            print(f"camera: {cam.width}x{cam.height}, fov {cam.fov} ({cam.fov_axis})")
        else:
            print(f"camera: {cam.width}x{cam.height}, {type(cam).__name__}")
    print(f"BVH: {bvh.num_nodes} nodes, depth {bvh.depth}, largest leaf {bvh.leaf_size}, SAH cost {bvh.sah_cost():.1f}")
    print(f"rays: {scene.accel_description()}")
    print(f"build: {scene.build_seconds:.3f} s")
    return 0


def _study(args: argparse.Namespace) -> int:
    from torchrt.study import format_table, run_study, to_json

    results = run_study(args.lesson or None, quick=args.quick, cache_dir=args.cache_dir, progress=True,
                        out_dir=args.out_dir)  # fmt: skip
    print(format_table(results))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(to_json(results))
        print(f"wrote {args.json}")
    return 0 if all(r.agrees for r in results) else 1


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``torchrt`` command."""
    from torchrt.film.adaptive import ADAPTIVE_MODES
    from torchrt.integrators import integrator_names
    from torchrt.integrators.path import STRATEGIES
    from torchrt.lights.lightset import SPHERE_SAMPLING
    from torchrt.lights.selection import LIGHT_SAMPLERS
    from torchrt.rendering import SAMPLERS
    from torchrt.scene.scene import ACCELS

    ap = argparse.ArgumentParser(prog="torchrt", description="A path tracer in PyTorch tensor code.")
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="render a scene to an image")
    r.add_argument(
        "scene", help="'demo', a built-in scene name (many_lights:N), a scene file (.json .toml .xml) or a mesh file"
    )
    r.add_argument("-o", "--output", type=Path, help="output image: .exr (every channel) or .png")
    r.add_argument("--png", type=Path, help="PNG preview path")
    r.add_argument("--png-channel", default="color", help="channel shown in the PNG (1-channel ones in false colour)")
    r.add_argument("--exposure", type=float, default=0.0, help="PNG exposure in stops")
    r.add_argument("--spp", type=int, help="samples per pixel (default: the scene's, else 4)")
    r.add_argument(
        "--integrator", choices=integrator_names(), help="default: the scene's when it exists, else eyelight"
    )
    from torchrt.sampling.samplers import DEFAULT_SAMPLER

    r.add_argument("--sampler", choices=SAMPLERS,
                   help=f"sample generator (default: the scene's, else {DEFAULT_SAMPLER}; zsobol is blue noise)")
    r.add_argument("--max-depth", type=int, help="path tracer: longest path (-1 unbounded; default: the scene's)")
    r.add_argument("--light-sampler", choices=LIGHT_SAMPLERS, help="path/direct: light selection (default power)")
    r.add_argument("--sphere-sampling", choices=SPHERE_SAMPLING, help="path/direct: sphere lights (default cone)")
    r.add_argument("--strategy", choices=STRATEGIES, help="path/direct: mis (default), light or bsdf sampling only")
    r.add_argument("--adaptive", choices=ADAPTIVE_MODES, help="adaptive sampling: quality (stop at --target) or budget")
    r.add_argument("--target", type=float, default=1e-3, help="quality mode: tone-mapped relative variance to reach")
    r.add_argument("--max-spp", type=int, default=1024, help="quality mode: most samples per pixel")
    r.add_argument("--clamp", type=float, help="clamp each sample's luminance to this value (fireflies)")
    r.add_argument("--checkpoint", type=Path, help="write the accumulation buffers here (EXR) every 60 s and on Ctrl-C")
    r.add_argument("--resume", type=Path, help="continue the render saved in this checkpoint")
    r.add_argument("--seed", type=int)
    r.add_argument("--resolution", help="WIDTHxHEIGHT (default: the scene's; 512x384 for demo and meshes)")
    r.add_argument("--frame", type=int, default=0, help="animation frame (scene files with an animation table)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scene value")
    r.add_argument("--device", default="cpu", help="torch device (cpu, cuda)")
    r.add_argument("--accel", choices=ACCELS, help="ray queries: auto (default, TORCHRT_ACCEL), native or tensor")
    r.add_argument("--frames", help="render animation frames A:B (B exclusive) into the folder -o DIR")
    r.add_argument("--backend", default="local", choices=("local", "ray"), help="where --frames run (default local)")
    r.add_argument("--ray-address", help="a running Ray cluster (default: RAY_ADDRESS, else a local one)")
    r.set_defaults(func=_render)
    i = sub.add_parser("info", help="print what a scene holds: shapes, materials, lights, BVH")
    i.add_argument("scene")
    i.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    i.add_argument("--accel", choices=ACCELS, help="ray queries: auto (default, TORCHRT_ACCEL), native or tensor")
    i.set_defaults(func=_info)
    st = sub.add_parser("study", help="run the lessons of the talk and print the reproduction table")
    st.add_argument("--quick", action="store_true",
                    help="small images and references (about 3 minutes on 2 cores; the full study takes about 40)")
    st.add_argument("--lesson", action="append", help="a lesson id (L1, L2, L5, L6, L7, L8, L13); repeatable")
    st.add_argument("--json", type=Path, help="also write the results as JSON")
    st.add_argument("--cache-dir", type=Path, help="where references are cached (default ~/.cache/torchrt/references)")
    st.add_argument("--out-dir", type=Path, help="where L7 writes its pattern plots (default: the cache dir)")
    st.set_defaults(func=_study)
    args = ap.parse_args(argv)
    from torchrt.scene.scene import SceneError

    try:
        return int(args.func(args))
    except (SceneError, FileNotFoundError, ValueError) as exc:
        print(f"torchrt: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
