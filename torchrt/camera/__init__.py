"""Cameras: primary rays for (pixel, sample) lanes and the matrices reprojection needs."""

from torchrt.camera.orthographic import OrthographicCamera
from torchrt.camera.perspective import PerspectiveCamera, look_at

__all__ = ["OrthographicCamera", "PerspectiveCamera", "look_at"]
