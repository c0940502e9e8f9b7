"""Texture lookups: a :class:`~torchrt.scene.specs.TextureSpec` evaluated at the uv of each lane.

``checkerboard`` follows Mitsuba 3 (``src/textures/checkerboard.cpp``): with ``uv`` mapped by
``to_uv``, a lane is ``color0`` where the fractional parts of u and v are both above 1/2 or both
at most 1/2, else ``color1``.
"""

from __future__ import annotations

import torch

from torchrt.scene.specs import TextureSpec

__all__ = ["eval_texture"]


def eval_texture(texture: TextureSpec, uv: torch.Tensor) -> torch.Tensor:
    """(N,3) colour of ``texture`` at (N,2) ``uv``.

    Example:
        >>> from torchrt.scene.specs import parse_material
        >>> spec = parse_material({"type": "diffuse", "reflectance": {"type": "checkerboard"}}, "m")
        >>> tex = spec.params["reflectance"]
        >>> eval_texture(tex, torch.tensor([[0.25, 0.25], [0.75, 0.25]]))[:, 0].tolist()
        [0.4000000059604645, 0.20000000298023224]
    """
    if texture.type != "checkerboard":
        raise ValueError(f"unknown texture {texture.type!r}; known: checkerboard")
    m = texture.params["to_uv"].to(device=uv.device, dtype=torch.float64)
    u = uv.double() @ m[:2, :2].T + m[:2, 2]
    high = (u - torch.floor(u)) > 0.5
    same = high[:, 0] == high[:, 1]
    c0 = texture.params["color0"].to(device=uv.device, dtype=uv.dtype)
    c1 = texture.params["color1"].to(device=uv.device, dtype=uv.dtype)
    return torch.where(same[:, None], c0, c1)
