"""Image output: PNG previews now; multi-layer EXR arrives with the scene-file issue."""

from torchrt.io.png import linear_to_srgb, write_png

__all__ = ["linear_to_srgb", "write_png"]
