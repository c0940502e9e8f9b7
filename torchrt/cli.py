"""``torchrt`` command line: ``render``, ``info`` and ``study``.

Every option of ``render`` is checked before the scene is built or a sample is taken
(:func:`check_render_args`), so a typo never costs a render; and a finished render is always
written: pixels that came out NaN or infinite are counted, reported and written as 0
(:func:`replace_non_finite`). The lists in ``--help`` (integrators, samplers, light samplers,
channels, lessons) come from the registries that the renderer itself reads.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any

from torchrt.cli_outputs import replace_non_finite, write_outputs

__all__ = ["check_render_args", "default_output", "main", "replace_non_finite", "scene_stem"]

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")
SCENE_SUFFIXES = (".json", ".toml", ".xml")
IMAGE_SUFFIXES = (".exr", ".png")
#: Largest width or height the command line accepts (the loader's limit, torchrt.scene.loader).
MAX_SIDE = 1 << 16
#: Integrator options that command-line flags set, flag to option name.
OPTION_FLAGS = {
    "max_depth": "--max-depth", "rr_depth": "--rr-depth", "light_sampler": "--light-sampler",
    "sphere_sampling": "--sphere-sampling", "strategy": "--strategy", "hide_emitters": "--hide-emitters",
    "split_lights": "--split-lights", "split_threshold": "--split-threshold", "shading": "--shading",
}  # fmt: skip
NON_FINITE_NOTE = (
    "A finished render is always written: pixels whose value came out NaN or infinite are counted, "
    "reported in a warning and written as 0 (depth and position keep +inf where nothing was hit)."
)


def _parse_set(items: list[str]) -> dict[str, Any]:
    """``key.path=value`` pairs; values are JSON when they parse as JSON, else strings.

    Example:
        >>> _parse_set(["camera.fov=30", "render.sampler=sobol"])
        {'camera.fov': 30, 'render.sampler': 'sobol'}
    """
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item or not item.split("=", 1)[0].strip():
            raise ValueError(f"--set {item!r}: expected key.path=value")
        key, text = item.split("=", 1)
        try:
            out[key.strip()] = json.loads(text)
        except json.JSONDecodeError:
            out[key.strip()] = text
    return out


def _parse_resolution(text: str | None) -> tuple[int, int] | None:
    """``WIDTHxHEIGHT`` as ``(width, height)``, each in ``1..MAX_SIDE``; None stays None.

    Example:
        >>> _parse_resolution("640x480")
        (640, 480)
    """
    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--resolution {text!r}: expected WIDTHxHEIGHT, e.g. 512x384") from None
    if not (1 <= w <= MAX_SIDE and 1 <= h <= MAX_SIDE):
        raise ValueError(f"--resolution {text!r}: width and height must be in 1..{MAX_SIDE}")
    return w, h


def scene_stem(scene_arg: str) -> str:
    """The name a scene's default output takes: a file's stem, a built-in's name (``many_lights:N`` too).

    Example:
        >>> scene_stem("scenes/cornell_box.xml"), scene_stem("many_lights:500"), scene_stem("demo")
        ('cornell_box', 'many_lights', 'demo')
    """
    path = Path(scene_arg)
    if path.suffix.lower() in (*SCENE_SUFFIXES, *MESH_SUFFIXES):
        return path.stem
    return scene_arg.partition(":")[0] or "render"


def default_output(scene_arg: str, output: Path | None, png: Path | None) -> Path | None:
    """Where a render goes: ``-o``; else, when no ``--png`` either, ``<scene name>.exr`` here (as Mitsuba does).

    Example:
        >>> default_output("scenes/cornell_box.json", None, None)
        PosixPath('cornell_box.exr')
        >>> default_output("demo", None, Path("p.png")) is None
        True
    """
    if output is not None or png is not None:
        return output
    return Path(f"{scene_stem(scene_arg)}.exr")


def _finite_number(value: float | None, flag: str, positive: bool = False) -> None:
    if value is None:
        return
    if not math.isfinite(value) or (positive and value <= 0):
        raise ValueError(f"{flag} {value}: expected a finite number{' > 0' if positive else ''}")


def check_render_args(args: argparse.Namespace) -> None:
    """Refuse a bad ``render`` option before the scene is loaded: each message names the flag.

    Raises:
        ValueError: an output that is neither .exr nor .png, a ``--png`` that is not .png, a
            non-finite ``--exposure``, a ``--spp``/``--max-spp``/``--threads``/``--rr-depth``
            below 1, a ``--max-depth`` that is neither >= 1 nor -1, a ``--target`` or ``--clamp``
            that is not a finite positive number, a malformed ``--resolution``, ``--set`` or
            ``--frames``, or options that only make sense together given apart.
    """
    out = args.output
    if out is not None and args.frames is None and out.suffix.lower() not in IMAGE_SUFFIXES:
        raise ValueError(f"{out}: output must be .exr or .png")
    if args.png is not None and args.png.suffix.lower() != ".png":
        raise ValueError(f"--png {args.png}: the preview must be a .png file")
    _finite_number(args.exposure, "--exposure")
    _finite_number(args.target, "--target", positive=True)
    _finite_number(args.clamp, "--clamp", positive=True)
    for flag, value in (("--spp", args.spp), ("--max-spp", args.max_spp), ("--threads", args.threads),
                        ("--rr-depth", args.rr_depth)):  # fmt: skip
        if value is not None and value < 1:
            raise ValueError(f"{flag} {value}: expected an integer >= 1")
    if args.max_depth is not None and args.max_depth < 1 and args.max_depth != -1:
        raise ValueError(f"--max-depth {args.max_depth}: expected an integer >= 1, or -1 (unbounded)")
    if args.frame < 0:
        raise ValueError(f"--frame {args.frame}: expected an integer >= 0")
    _parse_resolution(args.resolution)
    _parse_set(args.set)
    if args.frames is not None:
        _parse_frames(args.frames, sys.maxsize, "the command line")
        if args.output is None or args.output.suffix:
            raise ValueError("--frames writes frame_0000.exr ... into a folder: give -o DIR (without a suffix)")
        if args.adaptive or args.checkpoint or args.resume:
            raise ValueError("--frames renders uniform frames: --adaptive, --checkpoint and --resume are not available")
    if args.backend == "local" and args.ray_address:
        raise ValueError("--ray-address needs --backend ray")
    if args.scene == "demo" and args.set:
        raise ValueError("--set applies to scene files, not to the built-in demo")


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
            try:
                overrides = {**overrides, "count": int(count)}
            except ValueError:
                raise SceneError(f"{scene_arg}: expected {name}:N with an integer N") from None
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


def _scene_file(scene_arg: str) -> Path:
    """The scene file ``--frames`` renders: the path given, or a built-in scene's file by name."""
    from torchrt.scene.builtin import SCENES_DIR

    path = Path(scene_arg)
    if path.suffix.lower() in SCENE_SUFFIXES:
        return path
    builtin = SCENES_DIR / f"{scene_arg}.json"
    if builtin.is_file():
        return builtin
    raise ValueError(f"--frames needs a scene file ({' '.join(SCENE_SUFFIXES)}) or a built-in scene file's name, "
                     f"got {scene_arg!r}")  # fmt: skip


def _parse_frames(text: str, count: int, where: str) -> range:
    """``a:b`` (b exclusive), ``a:`` (to the end) or ``n`` (one frame) within ``[0, count)``.

    Example:
        >>> _parse_frames("2:5", 32, "x.json"), _parse_frames("30:", 32, "x.json")
        (range(2, 5), range(30, 32))
    """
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


def _chosen_options(args: argparse.Namespace) -> dict[str, Any]:
    """The integrator options the command line set (flags not given are left to the scene and the integrator)."""
    chosen = {name: getattr(args, name) for name in OPTION_FLAGS}
    if chosen["hide_emitters"] is not None:
        chosen["hide_emitters"] = True if chosen["hide_emitters"] == "direct" else chosen["hide_emitters"]
    return {k: v for k, v in chosen.items() if v is not None}


def _check_options(integrator: str, options: dict[str, Any]) -> None:
    """Refuse a flag the integrator has no option for, naming the flag and what the integrator takes."""
    from torchrt.integrators import get_integrator

    takes = get_integrator(integrator).options
    for name in options:
        if name not in takes:
            allowed = ", ".join(OPTION_FLAGS.get(k, k) for k in takes) or "none of these flags"
            raise ValueError(
                f"{OPTION_FLAGS[name]}: the {integrator!r} integrator has no such option; it takes {allowed}"
            )


def torchrt_version() -> str:
    """``torchrt.__version__``, read from the already imported package (Python imports it before this module).

    The layer rule (docs/architecture.md) keeps the command line from importing the package root
    by name, and the version must be the one of the code running, not of some installed copy.
    """
    return str(sys.modules["torchrt"].__version__)  # also under python -m torchrt.cli, where __name__ is __main__


def _metadata_value(value: Any) -> str | int | float:
    """An EXR header value: ints and finite floats as they are, everything else as text."""
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, int) and abs(value) < 1 << 31:
        return value
    if isinstance(value, float) and math.isfinite(value):
        return value
    return str(value)


def render_metadata(
    args: argparse.Namespace, scene: Any, integrator: str, spp: int, seed: int, options: dict[str, Any], out: Any
) -> dict[str, str | int | float]:
    """What the EXR header records: the render's arguments as the integrator used them, and the samples taken."""
    from torchrt.integrators import get_integrator
    from torchrt.scene.defaults import DEFAULT_MAX_DEPTH

    scene_defaults = getattr(scene, "render_options", {}) or {}
    meta: dict[str, Any] = {"spp": int(spp), "seed": str(seed), "integrator": integrator,
                            "sampler": str(args.sampler), "scene": str(args.scene),
                            "torchrt_version": torchrt_version()}  # fmt: skip
    for name, default in get_integrator(integrator).options.items():
        fallback = DEFAULT_MAX_DEPTH if name == "max_depth" and default is None else default  # no scene value
        meta[name] = options.get(name, scene_defaults.get(name, fallback))
    if integrator == "direct":
        meta["max_depth"] = 2
    meta["clamp"] = args.clamp if args.clamp is not None else "none"
    info = getattr(out, "info", {})
    if "shading" in info:
        meta["shading"] = info["shading"]  # what ran (the option may have said auto)
    if "accel" in info:
        meta["accel"] = info["accel"]
    if "nonfinite" in info:
        r, g, b = info["nonfinite"]
        meta["nonfinite_samples"] = f"R {r}, G {g}, B {b} (dropped)"
    taken = out["spp"]
    if args.adaptive is not None:
        meta |= {"adaptive": args.adaptive, "spp_mean": float(taken.mean()), "spp_min": int(taken.min()),
                 "spp_max": int(taken.max())}  # fmt: skip
    return {k: _metadata_value(v) for k, v in meta.items()}


def _render_frames(args: argparse.Namespace, spp: int, integrator: str, seed: int, options: dict) -> int:
    """``torchrt render SCENE --frames a:b -o DIR``: one EXR per frame, on this process or on Ray."""
    from torchrt.execution import get_backend
    from torchrt.execution.sequence import render_sequence

    file = _scene_file(args.scene)
    scene = _load(str(file), _parse_resolution(args.resolution), _parse_set(args.set), args.device)
    frames = _parse_frames(args.frames, int(getattr(scene, "frames", 1)), args.scene)
    resolution = _parse_resolution(args.resolution)
    overrides = {**_parse_set(args.set), **({"resolution": list(resolution)} if resolution else {})}
    t0 = time.perf_counter()
    backend = get_backend(args.backend, address=args.ray_address) if args.backend == "ray" else "local"
    try:
        render_sequence(file, frames, spp, out_dir=args.output, backend=backend, overrides=overrides,
                        integrator=integrator, sampler=args.sampler, seed=seed, clamp=args.clamp,
                        progress=not args.quiet, **options)  # fmt: skip
    finally:
        if not isinstance(backend, str):
            backend.close()
    elapsed = time.perf_counter() - t0
    if not args.quiet:
        print(f"{len(frames)} frames, {spp} spp, {integrator}, {args.backend}: {elapsed:.2f} s "
              f"-> {args.output}/frame_*.exr")  # fmt: skip
    return 0


def _resolve_integrator(args: argparse.Namespace, opts: dict[str, Any]) -> str:
    """``--integrator``, else the scene's when this version has it, else eyelight (with a warning)."""
    from torchrt.integrators import integrator_names

    integrator = args.integrator or opts.get("integrator", "eyelight")
    if integrator not in integrator_names():
        warnings.warn(
            f"{args.scene}: integrator {integrator!r} does not exist in this version; rendering with 'eyelight'",
            stacklevel=1,
        )
        integrator = "eyelight"
    return integrator


def _render(args: argparse.Namespace) -> int:
    import torch

    from torchrt.film.adaptive import AdaptiveOptions
    from torchrt.rendering import RenderInterrupted, render
    from torchrt.sampling.samplers import resolve_sampler
    from torchrt.scene.defaults import DEFAULT_SPP

    check_render_args(args)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    options = _chosen_options(args)
    if args.integrator is not None:
        _check_options(args.integrator, options)  # before loading: a wrong flag costs nothing
    if args.frames is not None:
        _scene_file(args.scene)
    scene = _load(args.scene, _parse_resolution(args.resolution), _parse_set(args.set), args.device, args.frame)
    opts = getattr(scene, "render_options", {}) or {}
    spp = args.spp or opts.get("spp", DEFAULT_SPP)
    integrator = _resolve_integrator(args, opts)
    _check_options(integrator, options)
    seed = args.seed if args.seed is not None else opts.get("seed", 0)
    args.sampler = resolve_sampler(args.sampler, scene)  # what the EXR metadata and the summary name
    if args.frames is not None:
        return _render_frames(args, spp, integrator, seed, options)
    args.output = default_output(args.scene, args.output, args.png)
    t0 = time.perf_counter()
    if args.accel is not None:
        os.environ["TORCHRT_ACCEL"] = args.accel  # scenes that frames and passes load in this process too
        scene.use_accel(args.accel)
    scene.build()
    adaptive = None
    if args.adaptive == "quality":
        adaptive = AdaptiveOptions("quality", target=args.target, min_spp=min(4, args.max_spp), max_spp=args.max_spp)
    elif args.adaptive == "budget":
        adaptive = AdaptiveOptions("budget", min_spp=max(2, min(4, int(spp))))
    checkpoint = args.checkpoint or args.resume
    try:
        out = render(
            scene, spp=spp, integrator=integrator, sampler=args.sampler, seed=seed, frame=args.frame,
            progress=not args.quiet, adaptive=adaptive, clamp=args.clamp, checkpoint=checkpoint, resume=args.resume,
            **options,
        )  # fmt: skip
    except RenderInterrupted as stop:
        where = f"; resume with --resume {stop.checkpoint}" if stop.checkpoint else " (no --checkpoint given)"
        print(f"interrupted: writing the partial image{where}", file=sys.stderr)
        write_outputs(args, stop.partial, render_metadata(args, scene, integrator, spp, seed, options, stop.partial))
        return 130
    elapsed = time.perf_counter() - t0
    meta = render_metadata(args, scene, integrator, spp, seed, options, out)
    written = write_outputs(args, out, meta)
    if not args.quiet:
        cam = scene.camera
        rate = float(out["spp"].sum()) / max(elapsed, 1e-9)
        taken = f"{meta['spp_mean']:.1f} spp (adaptive, mean)" if "spp_mean" in meta else f"{spp} spp"
        shading = f", shading: {out.info['shading']}" if "shading" in out.info else ""
        print(
            f"{cam.width}x{cam.height}, {taken}, {integrator}, {args.sampler} sampler, rays: {scene.accel}{shading}: "
            f"{elapsed:.2f} s ({rate:,.0f} samples/s) -> {', '.join(str(p) for p in written)}"
        )
        dropped = out.info.get("nonfinite", (0, 0, 0))
        if any(dropped):
            print(f"warning: dropped samples whose colour was NaN or infinite: R {dropped[0]}, G {dropped[1]}, "
                  f"B {dropped[2]} (the nonfinite layer shows where)", file=sys.stderr)  # fmt: skip
    return 0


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

    results = run_study(args.lesson or None, quick=args.quick, cache_dir=args.cache_dir, progress=not args.quiet,
                        out_dir=args.out_dir)  # fmt: skip
    print(format_table(results))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(to_json(results))
        print(f"wrote {args.json}")
    return 0 if all(r.agrees for r in results) else 1


def lesson_ids() -> list[str]:
    """The lesson ids: torchrt's and those installed packages register (by entry-point name, not imported)."""
    from importlib.metadata import entry_points

    from torchrt.study.registry import LESSONS, PLUGIN_GROUP

    ids = set(LESSONS) | {ep.name for ep in entry_points(group=PLUGIN_GROUP)}
    return sorted(ids, key=lambda s: int(s[1:]) if s[1:].isdigit() else 1 << 30)


def _render_parser(sub: Any) -> None:
    """The ``render`` subcommand; every list in its help comes from the registry the renderer reads."""
    from torchrt.channels import CHANNELS
    from torchrt.film.adaptive import ADAPTIVE_MODES
    from torchrt.integrators import get_integrator, integrator_names
    from torchrt.integrators.path import STRATEGIES
    from torchrt.lights.lightset import SPHERE_SAMPLING
    from torchrt.lights.selection import LIGHT_SAMPLERS
    from torchrt.rendering import SAMPLERS
    from torchrt.sampling.samplers import DEFAULT_SAMPLER
    from torchrt.scene.accel import ACCELS
    from torchrt.scene.defaults import DEFAULT_MAX_DEPTH, DEFAULT_SPP

    path = get_integrator("path").options
    r = sub.add_parser("render", help="render a scene to an image", description="Render a scene to an EXR or PNG.",
                       epilog=NON_FINITE_NOTE)  # fmt: skip
    r.add_argument("scene", help="'demo', a built-in scene name (many_lights:N), a scene file (.json .toml .xml) "
                                 "or a mesh file (.obj .ply .stl .glb .gltf .off)")  # fmt: skip
    r.add_argument("-o", "--output", type=Path,
                   help="output image: .exr (every channel) or .png; default: SCENE_NAME.exr in the working folder "
                        "(unless --png is given)")  # fmt: skip
    r.add_argument("--png", type=Path, help="PNG preview path")
    r.add_argument("--png-channel", default="color", choices=list(CHANNELS), metavar="CHANNEL",
                   help=f"channel shown in the PNG, one of {', '.join(CHANNELS)} (one-channel ones in false colour; "
                        f"default color)")  # fmt: skip
    r.add_argument("--exposure", type=float, default=0.0, help="exposure in stops of PNG outputs (-o x.png, --png)")
    r.add_argument("--spp", type=int, help=f"samples per pixel (default: the scene's, else {DEFAULT_SPP})")
    r.add_argument("--integrator", choices=integrator_names(),
                   help="default: the scene's when it exists, else eyelight")  # fmt: skip
    r.add_argument("--sampler", choices=SAMPLERS,
                   help=f"sample generator (default: the scene's, else {DEFAULT_SAMPLER}; zsobol is blue noise)")
    r.add_argument("--seed", type=int, help="seed of the random numbers; the same seed gives the same image "
                                            "(default: the scene's, else 0)")  # fmt: skip
    r.add_argument("--max-depth", type=int, help="path: longest path in segments (-1 unbounded; default: the "
                                                 f"scene's, else {DEFAULT_MAX_DEPTH})")  # fmt: skip
    r.add_argument("--rr-depth", type=int,
                   help=f"path: depth from which Russian roulette may end paths (default: the scene's, else "
                        f"{path['rr_depth']})")  # fmt: skip
    r.add_argument("--hide-emitters", nargs="?", const="direct", choices=("direct", "specular"),
                   help="path/direct: camera rays that see an emitter or the sky get black; 'specular' also hides "
                        "those seen through mirrors and glass (default: the scene's, else shown)")  # fmt: skip
    r.add_argument("--light-sampler", choices=LIGHT_SAMPLERS,
                   help=f"path/direct: light selection (default {path['light_sampler']})")
    r.add_argument("--sphere-sampling", choices=SPHERE_SAMPLING,
                   help=f"path/direct: sphere lights (default {path['sphere_sampling']})")
    r.add_argument("--split-lights", type=int, metavar="K",
                   help="path/direct: up to K light samples and shadow rays per vertex by the light BVH's adaptive "
                        "splitting (needs --light-sampler bvh; default 1, one light)")  # fmt: skip
    r.add_argument("--split-threshold", type=float, metavar="E",
                   help=f"path/direct: split light BVH nodes whose splitting error exceeds E in [0, 1] (default "
                        f"{path['split_threshold']})")  # fmt: skip
    from torchrt.integrators.native_path import SHADING

    r.add_argument("--shading", choices=SHADING,
                   help="path/direct: how paths are shaded: auto (default: the fused native kernel where it runs, "
                        "float32 scenes on the native CPU accelerator, else the tensor stages), fused, staged (the "
                        "tensor loop with native stage kernels) or tensor (the reference; CUDA, float64)")  # fmt: skip
    r.add_argument("--strategy", choices=STRATEGIES,
                   help=f"path/direct: both strategies MIS-weighted or one only (default {path['strategy']})")
    r.add_argument("--adaptive", choices=ADAPTIVE_MODES, help="adaptive sampling: quality (stop at --target) or budget")
    r.add_argument("--target", type=float, default=1e-3, help="quality mode: tone-mapped relative variance to reach")
    r.add_argument("--max-spp", type=int, default=1024, help="quality mode: most samples per pixel")
    r.add_argument("--clamp", type=float, help="clamp each sample's luminance to this value (fireflies)")
    r.add_argument("--checkpoint", type=Path, help="write the accumulation buffers here (EXR) every 60 s and on Ctrl-C")
    r.add_argument("--resume", type=Path, help="continue the render saved in this checkpoint")
    r.add_argument("--resolution", help="WIDTHxHEIGHT (default: the scene's; 512x384 for demo and meshes)")
    r.add_argument("--frame", type=int, default=0, help="animation frame (scene files with an animation table)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene file's value by key path (camera.fov=30); repeatable")  # fmt: skip
    r.add_argument("--device", default="cpu", help="torch device (cpu, cuda)")
    r.add_argument("--accel", choices=ACCELS, help=f"ray queries: {', '.join(ACCELS)} (default: TORCHRT_ACCEL, "
                                                   f"else {ACCELS[0]})")  # fmt: skip
    r.add_argument("--threads", type=int, help="CPU threads torch uses (torch.set_num_threads; default: all)")
    r.add_argument("--frames", help="render animation frames A:B (B exclusive) of a scene file or built-in scene "
                                    "into the folder -o DIR")  # fmt: skip
    r.add_argument("--backend", default="local", choices=("local", "ray"), help="where --frames run (default local)")
    r.add_argument("--ray-address", help="a running Ray cluster (default: RAY_ADDRESS, else a local one)")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no summary line (warnings remain)")
    r.set_defaults(func=_render)


def build_parser() -> argparse.ArgumentParser:
    """The ``torchrt`` argument parser (what ``--help`` shows and docs/cli.md describes)."""
    from torchrt.scene.accel import ACCELS

    ap = argparse.ArgumentParser(prog="torchrt", description="A path tracer in PyTorch tensor code.")
    ap.add_argument("--version", action="version", version=f"torchrt {torchrt_version()}")
    sub = ap.add_subparsers(dest="command", required=True)
    _render_parser(sub)
    i = sub.add_parser("info", help="print what a scene holds: shapes, materials, lights, BVH")
    i.add_argument("scene", help="'demo', a built-in scene name, a scene file or a mesh file (as for render)")
    i.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene file's value by key path; repeatable")  # fmt: skip
    i.add_argument("--accel", choices=ACCELS, help=f"ray queries: {', '.join(ACCELS)} (default: TORCHRT_ACCEL, "
                                                   f"else {ACCELS[0]})")  # fmt: skip
    i.set_defaults(func=_info)
    st = sub.add_parser("study", help="run the lessons of the talk and print the reproduction table")
    st.add_argument("--quick", action="store_true",
                    help="small images and references (about 3 minutes on 2 cores; the full study about 40 minutes, "
                         "plus about 6 for L19's matrix)")
    st.add_argument("--lesson", action="append", metavar="ID",
                    help=f"a lesson id, repeatable (default: all of {', '.join(lesson_ids())})")
    st.add_argument("--json", type=Path, help="also write the results as JSON")
    st.add_argument("--cache-dir", type=Path, help="where references are cached (default ~/.cache/torchrt/references)")
    st.add_argument("--out-dir", type=Path, help="where L7 writes its pattern plots (default: the cache dir)")
    st.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    st.set_defaults(func=_study)
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``torchrt`` command."""
    args = build_parser().parse_args(argv)
    from torchrt.scene.scene import SceneError

    try:
        return int(args.func(args))
    except (SceneError, FileNotFoundError, ValueError) as exc:
        print(f"torchrt: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
