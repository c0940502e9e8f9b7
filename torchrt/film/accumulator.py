"""The accumulator of a render: the colour film, the G-buffer sums, the outlier films, and passes.

A render shades (pixel, sample index) lanes and hands every lane's channels here. Colour goes
into a :class:`~torchrt.film.statistics.Film` (float64 Welford statistics and even/odd halves),
and into the outlier film of ``outliers="zirr"`` or ``"decoro"`` when one is on; the other
channels are summed per pixel in float64 and averaged at the end, except ``depth``, ``position``
and ``mesh_id``, which come from sample 0 so that they describe one consistent surface per pixel.
Samples are merged in index order, so the image does not depend on how the lanes were batched.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from torchrt.channels import RenderOutput, lanes_to_image
from torchrt.film.adaptive import tonemapped_error
from torchrt.film.statistics import Film, each_pixel_once

__all__ = ["FIRST_SAMPLE", "Accumulator", "PassInfo", "Shader", "report_pass"]

#: Channels taken from sample 0 so that they describe one consistent surface per pixel.
FIRST_SAMPLE = ("depth", "position", "mesh_id")
#: Channels summed per pixel and output as totals, not means (zeros where no lane had them).
COUNTS = {"nonfinite": 3}

#: ``shade(pixel, sample index) -> channels``: per-lane (N,C) tensors of one batch of lanes.
Shader = Callable[[torch.Tensor, torch.Tensor], dict[str, torch.Tensor]]


@dataclass(frozen=True)
class PassInfo:
    """What a ``render(callback=...)`` sees after each pass (images are (1,C,H,W) float32).

    Attributes:
        index: pass number from 0.
        image: the current mean colour.
        error: the tone-mapped relative variance per pixel (1,1,H,W) (:func:`~torchrt.film.adaptive.tonemapped_error`).
        active: (1,1,H,W) bool, the pixels that took samples in this pass.
        spp: (1,1,H,W) samples per pixel so far.
    """

    index: int
    image: torch.Tensor
    error: torch.Tensor
    active: torch.Tensor
    spp: torch.Tensor


class Accumulator:
    """The film (float64 Welford statistics of colour) plus the G-buffer sums of a render.

    Args:
        num: pixels, in raster order.
        device: where the buffers live.
        outliers: ``None``, ``"zirr"`` (:class:`~torchrt.film.fireflies.CascadedFilm`) or
            ``"decoro"`` (:class:`~torchrt.film.fireflies.DensityFilm`).
        size: ``(height, width)`` of the image (the outlier films' neighbourhoods are in the
            image plane).
    """

    def __init__(
        self, num: int, device: torch.device, outliers: str | None = None, size: tuple[int, int] = (0, 0)
    ) -> None:
        self.film = Film(1, num, 3, device)
        self.num = num
        self.device = device
        self.sums: dict[str, torch.Tensor] = {}
        self.first: dict[str, torch.Tensor] = {}
        self.passes = 0
        self.cascade = None
        if outliers == "zirr":
            from torchrt.film.fireflies import CascadedFilm

            self.cascade = CascadedFilm(*size, device=device)
        elif outliers == "decoro":
            from torchrt.film.fireflies import DensityFilm

            self.cascade = DensityFilm(*size, device=device)

    def restore(self, path: str | Path, key: str) -> None:
        """Load a checkpoint of the same render (its film was saved as one row of ``num`` pixels).

        Raises:
            ValueError: the checkpoint was made by a render with another ``key``.
        """
        from torchrt.film.checkpoint import load_checkpoint

        film, state = load_checkpoint(path, expect=(1, self.num, 3), device=self.device)
        if state.get("key") != key:
            raise ValueError(f"{path}: the checkpoint was made by a different render (scene, camera or arguments)")
        self.film, self.passes = film, int(state["passes"])
        self.sums = {k[4:]: v for k, v in state.items() if k.startswith("sum.")}
        self.first = {k[6:]: v for k, v in state.items() if k.startswith("first.")}

    def state(self, key: str, height: int, width: int) -> dict[str, Any]:
        """What a checkpoint stores beside the film: the render's key, the passes and the G-buffer buffers."""
        state: dict[str, Any] = {"key": key, "passes": self.passes, "width": width, "height": height}
        for name, t in self.sums.items():
            state[f"sum.{name}"] = t
        for name, t in self.first.items():
            state[f"first.{name}"] = t
        return state

    @property
    def count(self) -> torch.Tensor:
        """(P,) int64 samples taken per pixel (also each pixel's next sample index)."""
        return self.film.stats.count.long()

    def run_pass(self, shade: Shader, n: torch.Tensor, batch_lanes: int, bar: Any) -> None:
        """Take ``n[p]`` more samples in pixel ``p`` (indices ``count[p] ...``), rank by rank."""
        count = self.count
        ranks = int(n.max()) if n.numel() else 0
        # Lanes rank-major: rank j holds every pixel with n > j, sample index count + j.
        for j0 in range(0, ranks, max(1, batch_lanes // max(1, int((n > 0).sum())))):
            step = max(1, batch_lanes // max(1, int((n > 0).sum())))
            chunks = []
            for j in range(j0, min(ranks, j0 + step)):
                pix = (n > j).nonzero().flatten()
                chunks.append((pix, count[pix] + j))
            lane_pix = torch.cat([c[0] for c in chunks])
            lane_s = torch.cat([c[1] for c in chunks])
            ch = shade(lane_pix, lane_s)
            start = 0
            for pix, idx in chunks:
                sl = slice(start, start + pix.numel())
                start += pix.numel()
                self.add(pix, idx, {k: v[sl] for k, v in ch.items()})
            if bar is not None:
                bar.update(int(lane_pix.numel()))
        self.passes += 1

    def add(self, pix: torch.Tensor, idx: torch.Tensor, ch: dict[str, torch.Tensor]) -> None:
        """Merge lanes: pixel ``pix[i]`` gets sample ``idx[i]`` with channels ``ch[name][i]``."""
        color = torch.nan_to_num(ch["color"].double(), nan=0.0, posinf=0.0, neginf=0.0)
        self.film.add(pix, idx, color)
        # Every pixel once, in order (a uniform pass's rank): sums are plain additions.
        in_order = each_pixel_once(pix, self.num)
        if self.cascade is not None:
            self.cascade.add(pix, color)
        for name, lanes in ch.items():
            if name == "color":
                continue
            if name in FIRST_SAMPLE:
                zero = idx == 0
                if name not in self.first:
                    fill = math.inf if name == "depth" else (-1.0 if name == "mesh_id" else 0.0)
                    self.first[name] = torch.full((self.num, lanes.shape[1]), fill, dtype=lanes.dtype,
                                                  device=self.device)  # fmt: skip
                self.first[name][pix[zero]] = lanes[zero]
            else:
                if name not in self.sums:
                    self.sums[name] = torch.zeros(self.num, lanes.shape[1], dtype=torch.float64, device=self.device)
                if in_order:
                    self.sums[name] += lanes.double()
                else:
                    self.sums[name].index_add_(0, pix, lanes.double())

    def error(self, pooled_shape: tuple[int, int] | None = None) -> torch.Tensor:
        """(P,) tone-mapped relative variance of each pixel's mean.

        With ``pooled_shape = (H, W)`` the variance is first pooled over feature-similar
        neighbours (:func:`~torchrt.film.pooled.pooled_variance`, lesson L11), so that a pixel whose
        few samples have not yet found a bright path borrows its neighbours' estimate.
        """
        var = self.film.variance_of_mean()
        needed = ("normal", "albedo")
        if pooled_shape is not None and all(k in self.sums for k in needed) and "depth" in self.first:
            from torchrt.film.pooled import pooled_variance

            h, w = pooled_shape
            count = self.film.stats.count.clamp(min=1)[:, None]
            img = {k: lanes_to_image((self.sums[k] / count).float(), h, w) for k in needed}
            img["normal"] = torch.nn.functional.normalize(img["normal"], dim=1)
            depth = lanes_to_image(self.first["depth"].float(), h, w)
            mean = lanes_to_image(self.film.mean().float(), h, w)
            pooled = pooled_variance(lanes_to_image(var.float(), h, w), img["normal"], depth, img["albedo"], color=mean)
            var = pooled[0].permute(1, 2, 0).reshape(-1, var.shape[1]).double()
        return tonemapped_error(self.film.mean(), var)

    def output(self, height: int, width: int) -> RenderOutput:
        """The image so far: means, first-sample channels, variances and spp, nothing non-finite."""
        count = self.film.stats.count
        out: dict[str, torch.Tensor] = {"color": self.film.mean()}
        if self.cascade is not None:
            out["color"] = self.cascade.estimate()
        for name, total in self.sums.items():
            if name not in COUNTS:
                out[name] = total / count.clamp(min=1)[:, None]
        for name, channels in COUNTS.items():
            out[name] = self.sums.get(name, torch.zeros(self.num, channels, dtype=torch.float64, device=self.device))
        out.update(self.first)
        if bool((count > 1).any()):
            var = self.film.variance_of_mean()
            out["variance"] = var
            out["relative_variance"] = var / (self.film.mean() ** 2 + 1e-2)
        if "normal" in out:  # the contract's normal is unit length: renormalise the average
            out["normal"] = torch.nn.functional.normalize(out["normal"], dim=1)
        for name, value in out.items():  # nothing non-finite reaches the image (depth is inf on misses)
            if name != "depth":
                out[name] = torch.nan_to_num(value, nan=0.0, posinf=0.0, neginf=0.0)
        out["spp"] = count[:, None]
        return RenderOutput({k: lanes_to_image(v.float(), height, width) for k, v in out.items()})


def report_pass(
    callback: Callable[[PassInfo], None] | None, acc: Accumulator, height: int, width: int, active: torch.Tensor
) -> None:
    """Call ``callback`` with the :class:`PassInfo` of the pass just taken (no-op without a callback)."""
    if callback is None:
        return
    h, w = height, width
    callback(PassInfo(
        acc.passes - 1, lanes_to_image(acc.film.mean().float(), h, w), lanes_to_image(acc.error().float(), h, w),
        lanes_to_image(active, h, w), lanes_to_image(acc.film.stats.count.float(), h, w),
    ))  # fmt: skip
