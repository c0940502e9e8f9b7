"""The built-in demo scene: the Stanford bunny and two spheres on a ground plane (made in code)."""

from __future__ import annotations

import math
from pathlib import Path

import torch

from torchrt.camera import PerspectiveCamera
from torchrt.scene.data import scenes_dir
from torchrt.scene.scene import Scene

__all__ = ["BUNNY_PATH", "demo_scene", "mesh_scene"]

BUNNY_PATH = scenes_dir() / "meshes" / "bunny.obj"


def demo_scene(width: int = 512, height: int = 384, device: str = "cpu") -> Scene:
    """Bunny (Stanford 3D Scanning Repository) on a ground quad, with a large and a small sphere, lit.

    Materials: a grey diffuse ground, a warm rough-plastic bunny, a rough gold sphere (GGX,
    alpha 0.15) and a glass sphere. Lights: a warm spherical area light up and to the left, and a
    dim blue-white constant sky. Render settings: the path tracer, 16 spp, max depth 8 (what
    ``torchrt render demo`` uses unless told otherwise).

    Raises:
        FileNotFoundError: the bunny mesh is missing from ``scenes/meshes``.
    """
    from torchrt.scene.specs import parse_emitter, parse_material

    if not BUNNY_PATH.is_file():
        raise FileNotFoundError(f"{BUNNY_PATH}: the demo's bunny mesh is missing (it ships in scenes/meshes)")
    scene = Scene(device=device)
    ground = torch.tensor([[-1.0, 0.0335, -1.0], [1.0, 0.0335, -1.0], [1.0, 0.0335, 1.0], [-1.0, 0.0335, 1.0]])
    floor = parse_material({"type": "diffuse", "reflectance": [0.55, 0.55, 0.5]}, "demo.ground")
    scene.add_mesh(ground, [[0, 2, 1], [0, 3, 2]], name="ground", material=floor)
    bunny = scene.add_mesh_file(BUNNY_PATH, name="bunny")
    scene.materials[bunny] = parse_material(
        {"type": "roughplastic", "diffuse_reflectance": [0.75, 0.42, 0.25], "alpha": 0.2}, "demo.bunny"
    )
    gold = {"type": "roughconductor", "material": "Au", "alpha": 0.15, "distribution": "ggx"}
    scene.add_sphere([0.11, 0.0835, -0.02], 0.05, name="sphere", material=parse_material(gold, "demo.sphere"))
    glass = parse_material({"type": "dielectric", "int_ior": 1.5}, "demo.small sphere")
    scene.add_sphere([-0.12, 0.0535, 0.06], 0.02, name="small sphere", material=glass)
    scene.add_sphere([-0.35, 0.55, 0.3], 0.08, name="light",
                     emitter=parse_emitter({"type": "area", "radiance": [40.0, 34.0, 28.0]}, "demo.light",
                                           allowed=("area",)))  # fmt: skip
    scene.emitters = [parse_emitter({"type": "constant", "radiance": [0.25, 0.3, 0.4]}, "demo.sky")]
    scene.touch()
    scene.camera = PerspectiveCamera.from_look_at(
        [0.05, 0.16, 0.42], [0.0, 0.09, 0.0], [0, 1, 0], fov=40, width=width, height=height
    )
    scene.render_options = {"integrator": "path", "spp": 16, "max_depth": 8}
    return scene


def mesh_scene(path: str | Path, width: int = 512, height: int = 512, device: str = "cpu") -> Scene:
    """Any mesh file :meth:`Scene.add_mesh_file` reads, framed by a camera that looks at its bounding sphere."""
    scene = Scene(device=device)
    scene.add_mesh_file(path)
    lo, hi = (b.double().cpu() for b in scene.bounds())
    center, radius = (lo + hi) / 2, float((hi - lo).norm()) / 2
    fov = 40.0
    eye = center + torch.tensor([0.3, 0.25, 1.0], dtype=torch.float64) / math.sqrt(1.1525) * radius / math.sin(
        math.radians(fov / 2)
    )
    scene.camera = PerspectiveCamera.from_look_at(eye, center, [0.0, 1.0, 0.0], fov=fov, width=width, height=height)
    return scene
