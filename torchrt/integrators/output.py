"""RenderOutput: named (1,C,H,W) float32 channels (DESIGN.md output contract)."""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import torch

__all__ = ["CHANNELS", "RenderOutput", "lanes_to_image"]

#: Channel names and their widths. Integrators fill the ones they make; absent ones are absent.
CHANNELS = {
    "color": 3, "albedo": 3, "normal": 3, "depth": 1, "position": 3, "mesh_id": 1,
    "emission": 3, "motion": 2, "variance": 3, "relative_variance": 3, "moments": 2, "spp": 1,
}  # fmt: skip


def lanes_to_image(x: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Flat lanes (H*W,) or (H*W,C) in raster order to a (1,C,H,W) image."""
    if x.ndim == 1:
        x = x[:, None]
    return x.reshape(height, width, -1).permute(2, 0, 1).unsqueeze(0).contiguous()


class RenderOutput(Mapping[str, torch.Tensor]):
    """A read-only mapping from channel name to a (1,C,H,W) tensor.

    Example:
        >>> out = RenderOutput({"color": torch.zeros(1, 3, 2, 2)})
        >>> list(out), out["color"].shape
        (['color'], torch.Size([1, 3, 2, 2]))
    """

    def __init__(self, channels: Mapping[str, torch.Tensor]) -> None:
        for name, t in channels.items():
            if name not in CHANNELS:
                raise ValueError(f"unknown channel {name!r}; known channels: {', '.join(CHANNELS)}")
            if t.ndim != 4 or t.shape[0] != 1 or t.shape[1] != CHANNELS[name]:
                raise ValueError(f"channel {name!r} must be (1,{CHANNELS[name]},H,W), got {list(t.shape)}")
        self._channels = dict(channels)

    def __getitem__(self, name: str) -> torch.Tensor:
        return self._channels[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._channels)

    def __len__(self) -> int:
        return len(self._channels)

    def __repr__(self) -> str:
        shape = next(iter(self._channels.values())).shape if self._channels else ()
        return f"RenderOutput({', '.join(self._channels)}; {tuple(shape[2:])})"
