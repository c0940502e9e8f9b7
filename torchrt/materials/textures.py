"""Texture lookups: a :class:`~torchrt.scene.specs.TextureSpec` evaluated at the uv of each lane.

Both follow Mitsuba 3, with ``uv`` first mapped by ``to_uv``. ``checkerboard``
(``src/textures/checkerboard.cpp``): a lane is ``color0`` where the fractional parts of u and v
are both above 1/2 or both at most 1/2, else ``color1``. ``bitmap`` (``src/textures/bitmap.cpp``):
u runs along the image's columns and v down its rows from the top, filtered bilinearly (or
nearest) with the ``repeat``, ``mirror`` or ``clamp`` wrap mode.
"""

from __future__ import annotations

import torch

from torchrt.scene.specs import TextureSpec

__all__ = ["LUMINANCE", "eval_texture", "eval_texture_1"]

#: Rec. 709 luminance weights: how Mitsuba 3 reads an RGB texture where a number is wanted.
LUMINANCE = (0.212671, 0.715160, 0.072169)


def eval_texture(texture: TextureSpec, uv: torch.Tensor) -> torch.Tensor:
    """(N,3) colour of ``texture`` at (N,2) ``uv``.

    Example:
        >>> from torchrt.scene.specs import parse_material
        >>> spec = parse_material({"type": "diffuse", "reflectance": {"type": "checkerboard"}}, "m")
        >>> tex = spec.params["reflectance"]
        >>> eval_texture(tex, torch.tensor([[0.25, 0.25], [0.75, 0.25]]))[:, 0].tolist()
        [0.4000000059604645, 0.20000000298023224]
    """
    m = texture.params["to_uv"].to(device=uv.device, dtype=torch.float64)
    u = uv.double() @ m[:2, :2].T + m[:2, 2]
    if texture.type == "bitmap":
        return _bitmap(texture, u).to(uv.dtype)
    if texture.type != "checkerboard":
        raise ValueError(f"unknown texture {texture.type!r}; known: bitmap, checkerboard")
    high = (u - torch.floor(u)) > 0.5
    same = high[:, 0] == high[:, 1]
    c0 = texture.params["color0"].to(device=uv.device, dtype=uv.dtype)
    c1 = texture.params["color1"].to(device=uv.device, dtype=uv.dtype)
    return torch.where(same[:, None], c0, c1)


def eval_texture_1(texture: TextureSpec, uv: torch.Tensor) -> torch.Tensor:
    """(N,) the texture at ``uv`` where a number is wanted (a roughness): Mitsuba 3's ``eval_1``.

    The luminance of the colour, with one exception kept for agreement with Mitsuba 3: its
    checkerboard's ``eval_1`` gives ``color0`` where the fractional parts of u and v lie on
    *different* sides of 1/2, the opposite of its colour lookup (``eval``). torchrt does the
    same, so a Mitsuba scene's roughness pattern lands where Mitsuba puts it.
    """
    if texture.type == "checkerboard":
        swapped = TextureSpec("checkerboard", {**texture.params, "color0": texture.params["color1"],
                                               "color1": texture.params["color0"]})  # fmt: skip
        value = eval_texture(swapped, uv)
    else:
        value = eval_texture(texture, uv)
    return value @ torch.tensor(LUMINANCE, dtype=value.dtype, device=value.device)


def _wrap(i: torch.Tensor, size: int, mode: str) -> torch.Tensor:
    """Texel indices folded into ``[0, size)``: ``repeat``, ``mirror`` or ``clamp`` (Mitsuba's wrap modes)."""
    if mode == "clamp":
        return i.clamp(0, size - 1)
    if mode == "mirror":
        period = i.remainder(2 * size)
        return torch.where(period < size, period, 2 * size - 1 - period)
    return i.remainder(size)


def _bitmap(texture: TextureSpec, u: torch.Tensor) -> torch.Tensor:
    """Look up (N,2) float64 texture coordinates in a bitmap: u along the columns, v down the rows.

    ``bilinear`` (Mitsuba's default) blends the four texels around ``uv * size - 1/2``;
    ``nearest`` takes the texel ``floor(uv * size)``; indices are wrapped per ``wrap_mode``.
    """
    data = texture.params.get("data")
    if data is None:
        raise ValueError(f"bitmap {texture.params['filename']}: its pixels were not loaded (load the scene file)")
    data = data.to(u.device)
    h, w = data.shape[0], data.shape[1]
    flat = data.reshape(-1, 3).double()
    mode = texture.params["wrap_mode"]

    def texel(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        return flat.index_select(0, _wrap(y, h, mode) * w + _wrap(x, w, mode))

    if texture.params["filter_type"] == "nearest":
        return texel(torch.floor(u[:, 0] * w).long(), torch.floor(u[:, 1] * h).long())
    px, py = u[:, 0] * w - 0.5, u[:, 1] * h - 0.5
    x0, y0 = torch.floor(px), torch.floor(py)
    fx, fy = (px - x0)[:, None], (py - y0)[:, None]
    x0, y0 = x0.long(), y0.long()
    top = texel(x0, y0) * (1 - fx) + texel(x0 + 1, y0) * fx
    bottom = texel(x0, y0 + 1) * (1 - fx) + texel(x0 + 1, y0 + 1) * fx
    return top * (1 - fy) + bottom * fy
