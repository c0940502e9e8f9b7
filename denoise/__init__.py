"""Denoising of 1-spp renders with G-buffers (torch + kornia only); filters arrive with the denoising issue."""

__all__: list[str] = []
