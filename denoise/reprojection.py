"""Backward reprojection of history buffers by motion vectors, with a consistency test for every bilinear tap.

Pixel ``(i, j)`` has its centre at ``(x, y) = (j + 0.5, i + 0.5)``; the surface it sees was at
``prev_xy = xy + motion`` in the previous frame (``motion`` channel 0 is x, channel 1 is y, in pixels). The
history is read there bilinearly from the four previous pixel centres around ``prev_xy``, exactly the taps and
weights of ``torch.nn.functional.grid_sample(..., mode="bilinear", align_corners=False)`` (:func:`warp` is that
plain, untested resampling). :func:`reproject` gathers the four taps itself so that it can test each one, as SVGF
does (Schied et al. 2017, Sec. 4.2; Falcor's ``SVGFReproject.ps.slang``, ``isReprjValid``). A tap is consistent when

- it lies inside the image,
- it has the same mesh id (when both frames have one),
- both are background (``depth = +inf``), or both are surfaces with a relative depth difference
  ``|z - z_prev| / |z|`` below ``depth_threshold`` and a normal agreement ``n . n_prev`` above ``normal_threshold``.

The bilinear weights of the consistent taps are renormalised. A pixel whose consistent taps carry less than
``min_weight`` of the bilinear weight (Falcor: 0.01) is *disoccluded*: its history is dropped and its history length
reset to 0. Falcor's second chance, a 3x3 search for consistent pixels around a failed bilinear footprint, is not
done here. On CPU float32 tensors the same test and average run in one pass in the kernel of :mod:`denoise.native`.

The thresholds are relative rather than Falcor's screen-space-derivative ones (``|z - z'| / (fwidth z + 0.01) < 10``,
``distance(n, n') / (fwidth n + 0.01) < 16``): with motion vectors alone (no previous-frame matrices) the previous
depth of a surface point is not known exactly, and a relative bound of 10% tolerates camera motion along the view axis.

References:
    C. Schied et al., "Spatiotemporal variance-guided filtering", HPG 2017, Sec. 4.2; D. Nehab, P. Sander,
    J. Lawrence, N. Tatarchuk, J. Isidoro, "Accelerating real-time shading with reverse reprojection caching",
    Graphics Hardware 2007.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from denoise import native
from denoise.guides import unit_vectors

__all__ = ["Reprojection", "bilinear_taps", "pixel_centers", "reproject", "warp"]


@dataclass(frozen=True)
class Reprojection:
    """History read back along the motion vectors.

    Attributes:
        history: ``(B, C, H, W)`` reprojected history, 0 where not ``valid``.
        valid: ``(B, 1, H, W)`` bool, False where the pixel is disoccluded.
        history_len: ``(B, 1, H, W)`` reprojected history length, 0 where not ``valid``.
    """

    history: torch.Tensor
    valid: torch.Tensor
    history_len: torch.Tensor


def pixel_centers(height: int, width: int, device: torch.device | str = "cpu", dtype=torch.float32) -> torch.Tensor:
    """``(1, 2, H, W)`` pixel centres ``(x, y) = (j + 0.5, i + 0.5)``.

    Example:
        >>> pixel_centers(1, 2)[0, :, 0].tolist()
        [[0.5, 1.5], [0.5, 0.5]]
    """
    y = torch.arange(height, device=device, dtype=dtype) + 0.5
    x = torch.arange(width, device=device, dtype=dtype) + 0.5
    gy, gx = torch.meshgrid(y, x, indexing="ij")
    return torch.stack([gx, gy])[None]


def warp(image: torch.Tensor, motion: torch.Tensor, padding_mode: str = "zeros") -> torch.Tensor:
    """Plain bilinear backward warp of ``image`` (the previous frame) to the current frame, by ``grid_sample``.

    No consistency test; out-of-image taps read 0 (``padding_mode="zeros"``). :func:`reproject` is the tested form.

    Args:
        image: ``(B, C, H, W)`` previous-frame image.
        motion: ``(B, 2, H, W)`` pixels from this frame to the previous one.
        padding_mode: as for ``grid_sample``.

    Returns:
        ``(B, C, H, W)`` ``image`` sampled at ``xy + motion``.

    Example:
        >>> img = torch.arange(4.0).view(1, 1, 1, 4)
        >>> warp(img, torch.tensor([-1.0, 0.0]).view(1, 2, 1, 1).expand(1, 2, 1, 4))[0, 0, 0].tolist()
        [0.0, 0.0, 1.0, 2.0]
    """
    h, w = image.shape[-2:]
    prev = pixel_centers(h, w, image.device, motion.dtype) + motion
    # align_corners=False: -1 and +1 are the outer edges of the border pixels, so x in [0, W] maps to 2x/W - 1
    grid = torch.stack([prev[:, 0] * (2.0 / w) - 1.0, prev[:, 1] * (2.0 / h) - 1.0], dim=-1)
    return F.grid_sample(image, grid.to(image.dtype), mode="bilinear", padding_mode=padding_mode, align_corners=False)


def bilinear_taps(motion: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The four bilinear taps around ``xy + motion``: previous-frame pixel columns, rows and weights.

    Tap ``k`` is ``(x0 + (k & 1), y0 + (k >> 1))`` for the pixel ``(x0, y0)`` whose centre is the nearest one up and
    left of ``prev_xy``; weights are those of ``grid_sample`` with ``align_corners=False``.

    Args:
        motion: ``(B, 2, H, W)`` pixels from this frame to the previous one.

    Returns:
        ``(col, row, weight, inside)``, each ``(B, 4, H, W)``: int64 columns and rows (possibly outside the image),
        bilinear weights summing to 1, and a bool mask of taps inside the image.
    """
    h, w = motion.shape[-2:]
    dt = motion.dtype if motion.is_floating_point() else torch.float32
    # continuous previous-frame coordinate in units where pixel centres are integers
    prev = pixel_centers(h, w, motion.device, dt) + motion.to(dt) - 0.5
    x0f, y0f = torch.floor(prev[:, 0:1]), torch.floor(prev[:, 1:2])
    ax, ay = prev[:, 0:1] - x0f, prev[:, 1:2] - y0f
    # a NaN, infinite or huge coordinate lands far outside the image (its cast to int64 would be undefined)
    x0, y0 = (x.double().nan_to_num(-1e9).clamp(-1e9, 1e9).long() for x in (x0f, y0f))
    col = torch.cat([x0, x0 + 1, x0, x0 + 1], dim=1)
    row = torch.cat([y0, y0, y0 + 1, y0 + 1], dim=1)
    weight = torch.cat([(1 - ax) * (1 - ay), ax * (1 - ay), (1 - ax) * ay, ax * ay], dim=1)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    return col, row, weight, inside


def reproject(
    history: torch.Tensor,
    history_len: torch.Tensor,
    motion: torch.Tensor,
    depth: torch.Tensor,
    normal: torch.Tensor,
    prev_depth: torch.Tensor,
    prev_normal: torch.Tensor,
    mesh_id: torch.Tensor | None = None,
    prev_mesh_id: torch.Tensor | None = None,
    depth_threshold: float = 0.1,
    normal_threshold: float = 0.9,
    min_weight: float = 0.01,
) -> Reprojection:
    """Read a history buffer back along the motion vectors, keeping only consistent taps (see the module docstring).

    Args:
        history: ``(B, C, H, W)`` previous-frame buffers (colour history, moments, ... stacked on channels).
        history_len: ``(B, 1, H, W)`` previous-frame history length (frames accumulated).
        motion: ``(B, 2, H, W)`` pixels from this frame to the previous one.
        depth: ``(B, 1, H, W)`` this frame's view-space z, ``+inf`` on background.
        normal: ``(B, 3, H, W)`` this frame's normals.
        prev_depth: ``(B, 1, H, W)`` the previous frame's depth.
        prev_normal: ``(B, 3, H, W)`` the previous frame's normals.
        mesh_id: ``(B, 1, H, W)`` this frame's mesh ids, or None to skip the id test (compared in ``history``'s
            dtype: exact for ids below 2^24 in float32).
        prev_mesh_id: ``(B, 1, H, W)`` the previous frame's mesh ids, or None.
        depth_threshold: largest relative depth difference ``|z - z_prev| / |z|`` of a consistent tap.
        normal_threshold: smallest ``n . n_prev`` (unit normals) of a consistent tap.
        min_weight: a pixel whose consistent taps hold less bilinear weight than this is disoccluded (Falcor 0.01).

    Returns:
        The :class:`Reprojection`: history (renormalised over consistent taps), validity and history length (the
        same weighted average of the previous lengths, 0 where disoccluded).

    Shape:
        All inputs share ``(B, H, W)``.

    References:
        Schied et al. 2017, Sec. 4.2; Falcor ``SVGFReproject.ps.slang``.

    Example:
        >>> hist = torch.arange(6.0).view(1, 1, 2, 3)
        >>> z, n = torch.ones(1, 1, 2, 3), torch.zeros(1, 3, 2, 3)
        >>> n[:, 2] = 1
        >>> r = reproject(hist, torch.ones_like(z), torch.zeros(1, 2, 2, 3), z, n, z, n)
        >>> torch.equal(r.history, hist), bool(r.valid.all())
        (True, True)
    """
    b, c, h, w = history.shape
    for name, x, ch in (
        ("history_len", history_len, 1),
        ("motion", motion, 2),
        ("depth", depth, 1),
        ("normal", normal, 3),
        ("prev_depth", prev_depth, 1),
        ("prev_normal", prev_normal, 3),
        ("mesh_id", mesh_id, 1),
        ("prev_mesh_id", prev_mesh_id, 1),
    ):
        if x is not None and tuple(x.shape) != (b, ch, h, w):
            raise ValueError(f"{name} must have shape {[b, ch, h, w]} to match history; got {list(x.shape)}")
    if b * h * w == 0:  # nothing to read or write
        none = torch.zeros((b, 1, h, w), dtype=torch.bool, device=history.device)
        return Reprojection(torch.zeros_like(history), none, torch.zeros_like(history_len))
    ids_ok = all(x is None or x.device.type == "cpu" for x in (mesh_id, prev_mesh_id))
    if c > 0 and ids_ok and native.usable(history, history_len, motion, depth, normal, prev_depth, prev_normal):
        out, ok, length = native.reproject_native(
            history, history_len, motion, depth, normal, prev_depth, prev_normal, mesh_id, prev_mesh_id,
            depth_threshold, normal_threshold, min_weight,
        )  # fmt: skip
        return Reprojection(out, ok, length)
    dt, dev = history.dtype, history.device
    col, row, weight, inside = bilinear_taps(motion)
    weight = weight.to(dt)
    # flat indices into the previous frame, batch included
    base = (torch.arange(b, device=dev) * (h * w)).view(b, 1, 1, 1)
    index = base + row.clamp(0, h - 1) * w + col.clamp(0, w - 1)

    def channels_last(x: torch.Tensor) -> torch.Tensor:
        return x.permute(0, 2, 3, 1)

    zero = torch.zeros((), dtype=dt, device=dev)
    z_bg = torch.isposinf(depth[:, 0])
    z = torch.where(z_bg, zero, depth[:, 0].to(dt))
    n = channels_last(unit_vectors(normal.to(dt)))
    prev_bg = torch.isposinf(prev_depth)
    use_ids = mesh_id is not None and prev_mesh_id is not None
    # everything a tap reads, one row of K values per previous-frame pixel (one index_select per tap):
    # [z, normal (3), background, mesh id (optional), history (C), history length]
    parts = [
        torch.where(prev_bg, zero, prev_depth.to(dt)),
        unit_vectors(prev_normal.to(dt)),
        prev_bg.to(dt),
    ]
    if use_ids:
        parts.append(prev_mesh_id.to(dt))  # type: ignore[union-attr]
        ids = mesh_id[:, 0].to(dt)  # type: ignore[index]
    v0 = 6 if use_ids else 5
    prev = channels_last(torch.cat([*parts, history, history_len.to(dt)], dim=1)).reshape(b * h * w, -1)

    acc = torch.zeros(b, h, w, c + 1, dtype=dt, device=dev)
    wsum = torch.zeros(b, h, w, dtype=dt, device=dev)
    tiny = torch.finfo(dt).tiny
    for k in range(4):
        tap = prev.index_select(0, index[:, k].reshape(-1)).view(b, h, w, -1)
        zq, bgq = tap[..., 0], tap[..., 4] > 0
        rel = (z - zq).abs_().div_(z.abs().clamp_min(tiny))
        dot = (n * tap[..., 1:4]).sum(-1)
        surface_ok = (rel < depth_threshold) & (dot > normal_threshold)
        ok = inside[:, k] & torch.where(z_bg | bgq, z_bg & bgq, surface_ok)
        if use_ids:
            ok = ok & (tap[..., 5] == ids)
        wk = torch.where(ok, weight[:, k], zero)
        acc.addcmul_(tap[..., v0:], wk[..., None])
        wsum.add_(wk)
    valid = wsum > min_weight
    out = torch.where(valid[..., None], acc / wsum.clamp_min(min_weight)[..., None], zero).permute(0, 3, 1, 2)
    valid = valid[:, None]
    return Reprojection(out[:, :c], valid, out[:, c:])
