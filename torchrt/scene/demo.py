"""The built-in demo scene: the Stanford bunny and two spheres on a ground plane (made in code)."""

from __future__ import annotations

import math
from pathlib import Path

import torch

from torchrt.camera import PerspectiveCamera
from torchrt.scene.scene import Scene

__all__ = ["BUNNY_PATH", "demo_scene", "mesh_scene"]

BUNNY_PATH = Path(__file__).resolve().parents[2] / "scenes" / "meshes" / "bunny.obj"


def demo_scene(width: int = 512, height: int = 384, device: str = "cpu") -> Scene:
    """Bunny (Stanford 3D Scanning Repository) on a ground quad, with a large and a small sphere.

    Raises:
        FileNotFoundError: the bunny mesh is missing from ``scenes/meshes``.
    """
    if not BUNNY_PATH.is_file():
        raise FileNotFoundError(f"{BUNNY_PATH}: the demo's bunny mesh is missing (it ships in scenes/meshes)")
    scene = Scene(device=device)
    ground = torch.tensor([[-1.0, 0.0335, -1.0], [1.0, 0.0335, -1.0], [1.0, 0.0335, 1.0], [-1.0, 0.0335, 1.0]])
    scene.add_mesh(ground, [[0, 2, 1], [0, 3, 2]], name="ground")
    scene.add_trimesh(BUNNY_PATH, name="bunny")
    scene.add_sphere([0.11, 0.0835, -0.02], 0.05, name="sphere")
    scene.add_sphere([-0.12, 0.0535, 0.06], 0.02, name="small sphere")
    scene.camera = PerspectiveCamera.from_look_at(
        [0.05, 0.16, 0.42], [0.0, 0.09, 0.0], [0, 1, 0], fov=40, width=width, height=height
    )
    return scene


def mesh_scene(path: str | Path, width: int = 512, height: int = 512, device: str = "cpu") -> Scene:
    """Any mesh file trimesh reads, framed by a camera that looks at its bounding sphere."""
    scene = Scene(device=device)
    scene.add_trimesh(path)
    lo, hi = (b.double().cpu() for b in scene.bounds())
    center, radius = (lo + hi) / 2, float((hi - lo).norm()) / 2
    fov = 40.0
    eye = center + torch.tensor([0.3, 0.25, 1.0], dtype=torch.float64) / math.sqrt(1.1525) * radius / math.sin(
        math.radians(fov / 2)
    )
    scene.camera = PerspectiveCamera.from_look_at(eye, center, [0.0, 1.0, 0.0], fov=fov, width=width, height=height)
    return scene
