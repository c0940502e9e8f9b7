"""Reading texture images: 8-bit PNG and JPEG (through Pillow) and EXR, as (H,W,3) float32 tensors."""

from __future__ import annotations

from pathlib import Path

import torch

__all__ = ["read_image", "srgb_to_linear"]


def srgb_to_linear(x: torch.Tensor) -> torch.Tensor:
    """The exact sRGB decoding curve (IEC 61966-2-1), as Mitsuba 3 applies it to 8-bit textures.

    Example:
        >>> [round(v, 4) for v in srgb_to_linear(torch.tensor([0.0, 0.04045, 0.5, 1.0])).tolist()]
        [0.0, 0.0031, 0.214, 1.0]
    """
    return torch.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def read_image(path: str | Path) -> tuple[torch.Tensor, bool]:
    """The pixels of ``path`` as (H,W,3) float32, row 0 the image's top, and whether they were 8-bit.

    8-bit images come back in [0, 1] as stored (still sRGB-encoded); EXR files as their linear
    values. Grey images are repeated over the three channels; alpha is dropped.

    Raises:
        FileNotFoundError: no such file.
        ValueError: a format other than PNG, JPEG or EXR, or a file that does not decode.
        ImportError: PNG or JPEG without Pillow installed (``pip install pillow``).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such image")
    suffix = path.suffix.lower()
    if suffix == ".exr":
        from torchrt.io.exr import read_exr

        color = read_exr(path).get("color")
        if color is None:
            raise ValueError(f"{path}: the EXR has no R, G, B channels")
        return color[0].permute(1, 2, 0).float().contiguous(), False
    if suffix not in (".png", ".jpg", ".jpeg"):
        raise ValueError(f"{path}: unsupported image format {suffix!r}; supported: .png, .jpg, .jpeg, .exr")
    try:
        from PIL import Image
    except ImportError as exc:  # pragma: no cover - Pillow is a dependency
        raise ImportError(f"{path}: reading PNG and JPEG textures needs Pillow (pip install pillow)") from exc
    import numpy as np

    try:
        with Image.open(path) as im:
            if im.mode in ("I;16", "I", "F"):
                raise ValueError(f"{path}: only 8-bit PNG and JPEG images are supported (mode {im.mode})")
            arr = np.asarray(im.convert("RGB"), dtype=np.float32) / 255.0
    except OSError as exc:
        raise ValueError(f"{path}: could not decode the image ({exc})") from None
    return torch.from_numpy(arr.copy()), True
