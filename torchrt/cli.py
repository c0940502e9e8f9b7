"""``torchrt`` command line: ``render`` and ``info``."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

__all__ = ["main"]


def _load(scene_arg: str, width: int, height: int, device: str):
    from torchrt.demo import demo_scene, mesh_scene
    from torchrt.scene.scene import SceneError

    if scene_arg == "demo":
        return demo_scene(width, height, device)
    path = Path(scene_arg)
    if path.suffix.lower() in (".obj", ".ply", ".stl", ".glb", ".gltf", ".off"):
        return mesh_scene(path, width, height, device)
    raise SceneError(
        f"{scene_arg}: not a scene torchrt can load yet; use 'demo' or a mesh file "
        "(.obj .ply .stl .glb .gltf .off). Scene files (.json/.toml/.xml) arrive with the scene loader."
    )


def _render(args: argparse.Namespace) -> int:
    import torch

    from torchrt.io.png import write_png
    from torchrt.render import render

    if args.output and args.output.suffix.lower() != ".png":
        raise ValueError(f"{args.output}: only .png output exists so far (EXR arrives with the scene-file issue)")
    scene = _load(args.scene, args.width, args.height, args.device)
    t0 = time.perf_counter()
    scene.build()
    print(f"{scene}: BVH built in {scene.build_seconds:.2f} s", file=sys.stderr)
    out = render(scene, spp=args.spp, integrator=args.integrator, sampler=args.sampler, seed=args.seed, progress=True)
    elapsed = time.perf_counter() - t0
    color = out["color"]
    if not bool(torch.isfinite(color).all()):
        raise RuntimeError("the render produced non-finite pixels; refusing to write them")
    if args.png:
        print(f"wrote {write_png(args.png, color)}", file=sys.stderr)
    if args.output:
        if args.output.suffix.lower() == ".png":
            print(f"wrote {write_png(args.output, color)}", file=sys.stderr)
        else:
            print(
                f"{args.output}: only .png output exists so far (EXR arrives with the scene-file issue)",
                file=sys.stderr,
            )
            return 2
    print(f"{args.width}x{args.height} at {args.spp} spp in {elapsed:.2f} s", file=sys.stderr)
    return 0


def _info(args: argparse.Namespace) -> int:
    scene = _load(args.scene, 64, 64, "cpu").build()
    bvh = scene.bvh
    print(f"{scene}")
    print(f"shapes: {', '.join(scene.shape_names)}")
    print(f"BVH: {bvh.num_nodes} nodes, depth {bvh.depth}, largest leaf {bvh.leaf_size}, SAH cost {bvh.sah_cost():.1f}")
    print(f"build: {scene.build_seconds:.3f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``torchrt`` command."""
    from torchrt.render import INTEGRATORS, SAMPLERS

    ap = argparse.ArgumentParser(prog="torchrt", description="A path tracer in PyTorch tensor code.")
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="render a scene to an image")
    r.add_argument("scene", help="'demo' (built-in) or a mesh file")
    r.add_argument("-o", "--output", type=Path, help="output image (.png for now)")
    r.add_argument("--png", type=Path, help="PNG preview path")
    r.add_argument("--spp", type=int, default=4, help="samples per pixel (default 4)")
    r.add_argument("--integrator", default="eyelight", choices=INTEGRATORS)
    r.add_argument("--sampler", default="independent", choices=SAMPLERS)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--width", type=int, default=512)
    r.add_argument("--height", type=int, default=384)
    r.add_argument("--device", default="cpu", help="torch device (cpu, cuda)")
    r.set_defaults(func=_render)
    i = sub.add_parser("info", help="print scene and BVH statistics")
    i.add_argument("scene")
    i.set_defaults(func=_info)
    args = ap.parse_args(argv)
    from torchrt.scene.scene import SceneError

    try:
        return int(args.func(args))
    except (SceneError, FileNotFoundError, ValueError) as exc:
        print(f"torchrt: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
