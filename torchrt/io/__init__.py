"""Files: PNG previews and multi-layer float32 EXR files of render outputs; mesh files in (:mod:`torchrt.io.meshes`)."""

from torchrt.io.exr import EXR_CHANNELS, read_exr, read_exr_metadata, write_exr
from torchrt.io.png import false_color, linear_to_srgb, write_png

__all__ = ["EXR_CHANNELS", "false_color", "linear_to_srgb", "read_exr", "read_exr_metadata", "write_exr", "write_png"]
