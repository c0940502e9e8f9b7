"""Cameras: primary rays for (pixel, sample) lanes and the matrices reprojection needs."""

from torchrt.camera.perspective import PerspectiveCamera, look_at

__all__ = ["PerspectiveCamera", "look_at"]
