"""Integrators and the RenderOutput contract."""

from torchrt.integrators.eyelight import shade_eyelight
from torchrt.integrators.output import CHANNELS, RenderOutput, lanes_to_image

__all__ = ["CHANNELS", "RenderOutput", "lanes_to_image", "shade_eyelight"]
