"""PNG previews of linear-radiance images (no dependency beyond zlib)."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import torch

__all__ = ["false_color", "linear_to_srgb", "write_png"]

#: Viridis at 9 control points (sRGB-encoded), interpolated linearly in between.
_VIRIDIS = torch.tensor(
    [[0.267, 0.005, 0.329], [0.283, 0.141, 0.458], [0.254, 0.265, 0.530], [0.207, 0.372, 0.553],
     [0.164, 0.471, 0.558], [0.128, 0.567, 0.551], [0.135, 0.659, 0.518], [0.267, 0.749, 0.441],
     [0.993, 0.906, 0.144]]
)  # fmt: skip


def false_color(
    x: torch.Tensor, vmin: float | None = None, vmax: float | None = None, log: bool = False
) -> torch.Tensor:
    """Map a (1,1,H,W) or (H,W) scalar image to a (1,3,H,W) viridis image, already sRGB-encoded.

    Args:
        x: the values (depth, variance, spp, ...); non-finite pixels become black.
        vmin: value mapped to the low end (default: the 1st percentile of the finite values).
        vmax: value mapped to the high end (default: the 99th percentile).
        log: map ``log10`` of the values (for variance); values <= 0 become black.

    Returns:
        (1,3,H,W) float32 in [0, 1]; write it with ``write_png(..., srgb=False)``.
    """
    v = x.reshape(x.shape[-2], x.shape[-1]).detach().double().cpu()
    ok = torch.isfinite(v)
    if log:
        ok = ok & (v > 0)
        v = torch.where(ok, v.clamp(min=1e-300).log10(), v)
    finite = v[ok]
    lo = float(torch.quantile(finite, 0.01)) if vmin is None and finite.numel() else (vmin or 0.0)
    hi = float(torch.quantile(finite, 0.99)) if vmax is None and finite.numel() else (vmax or 1.0)
    if log and vmin is not None:
        lo = torch.log10(torch.tensor(vmin)).item()
    if log and vmax is not None:
        hi = torch.log10(torch.tensor(vmax)).item()
    t = ((v - lo) / (hi - lo if hi > lo else 1.0)).clamp(0, 1)
    pos = t * (_VIRIDIS.shape[0] - 1)
    i0 = pos.floor().long().clamp(max=_VIRIDIS.shape[0] - 2)
    w = (pos - i0)[..., None]
    rgb = _VIRIDIS.double()[i0] * (1 - w) + _VIRIDIS.double()[i0 + 1] * w
    rgb = torch.where(ok[..., None], rgb, torch.zeros_like(rgb))
    return rgb.permute(2, 0, 1)[None].float()


def linear_to_srgb(x: torch.Tensor) -> torch.Tensor:
    """The sRGB transfer curve (IEC 61966-2-1) of linear values clamped to ``[0, 1]``; NaN maps to 0."""
    x = torch.nan_to_num(x, nan=0.0, posinf=1.0, neginf=0.0).clamp(0.0, 1.0)
    return torch.where(x <= 0.0031308, 12.92 * x, 1.055 * x.clamp(min=1e-12) ** (1 / 2.4) - 0.055)


def write_png(path: str | Path, image: torch.Tensor, exposure: float = 0.0, srgb: bool = True) -> Path:
    """Write a (1,C,H,W) or (C,H,W) linear image (C = 1 or 3) as an 8-bit sRGB PNG.

    Args:
        path: output file; parent folders are created.
        image: linear radiance (values above 1 clip).
        exposure: scale by ``2**exposure`` before the transfer curve.
        srgb: apply the sRGB transfer curve (False for images already encoded, e.g. :func:`false_color`).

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
    scaled = img.detach().float().cpu() * 2.0**exposure
    encoded = linear_to_srgb(scaled) if srgb else torch.nan_to_num(scaled, nan=0.0).clamp(0, 1)
    rgb = (encoded * 255.0 + 0.5).to(torch.uint8)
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
