"""PNG previews of linear-radiance images (no dependency beyond zlib)."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import torch

__all__ = ["linear_to_srgb", "write_png"]


def linear_to_srgb(x: torch.Tensor) -> torch.Tensor:
    """The sRGB transfer curve (IEC 61966-2-1) of linear values clamped to ``[0, 1]``; NaN maps to 0."""
    x = torch.nan_to_num(x, nan=0.0, posinf=1.0, neginf=0.0).clamp(0.0, 1.0)
    return torch.where(x <= 0.0031308, 12.92 * x, 1.055 * x.clamp(min=1e-12) ** (1 / 2.4) - 0.055)


def write_png(path: str | Path, image: torch.Tensor, exposure: float = 0.0) -> Path:
    """Write a (1,C,H,W) or (C,H,W) linear image (C = 1 or 3) as an 8-bit sRGB PNG.

    Args:
        path: output file; parent folders are created.
        image: linear radiance (values above 1 clip).
        exposure: scale by ``2**exposure`` before the transfer curve.

    Returns:
        The path written.

    Raises:
        ValueError: the image shape is not (1,C,H,W) or (C,H,W) with C in (1, 3).
    """
    img = image[0] if image.ndim == 4 else image
    if img.ndim != 3 or img.shape[0] not in (1, 3):
        raise ValueError(f"write_png needs a (1,C,H,W) or (C,H,W) image with C = 1 or 3, got {list(image.shape)}")
    if img.shape[0] == 1:
        img = img.expand(3, -1, -1)
    rgb = (linear_to_srgb(img.detach().float().cpu() * 2.0**exposure) * 255.0 + 0.5).to(torch.uint8)
    h, w = rgb.shape[1:]
    rows = rgb.permute(1, 2, 0).reshape(h, w * 3)
    raw = torch.cat([torch.zeros(h, 1, dtype=torch.uint8), rows], 1).numpy().tobytes()

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(png)
    return out
