"""Scenes: shapes in one acceleration structure, and the ray-casting contract ``trace``/``occluded``."""

from torchrt.scene.scene import Scene, SceneError, SurfaceInteraction

__all__ = ["Scene", "SceneError", "SurfaceInteraction"]
