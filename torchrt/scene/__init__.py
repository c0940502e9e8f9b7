"""Scenes: shapes in one acceleration structure, the ray-casting contract, and scene files."""

from torchrt.scene.loader import load_scene
from torchrt.scene.scene import Scene, SceneError, SurfaceInteraction
from torchrt.scene.specs import EmitterSpec, MaterialSpec

__all__ = ["EmitterSpec", "MaterialSpec", "Scene", "SceneError", "SurfaceInteraction", "load_scene"]
