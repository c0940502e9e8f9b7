"""Edge-stopping guides: depth, its screen-space gradient, unit normals and a surface label, per pixel.

The spatial filters of SVGF weight a neighbour ``q`` of pixel ``p`` by how likely both see the same smooth
surface (Schied et al. 2017, Sec. 4.4, Eqs. 3-4)::

    w_z = exp(-|z(p) - z(q)| / (sigma_z |grad z(p) . (p - q)| + eps_z))
    w_n = max(0, n(p) . n(q)) ^ sigma_n

:class:`Guides` holds what these need, prepared once per frame, and :func:`guide_exponent` gives
``-log(w_z w_n)`` for one tap offset over the whole image (padding plus slicing, no per-pixel loop). Choices:

- The depth gradient is a one-sided difference, the one of smaller magnitude on each axis, taken only towards a
  neighbour on a surface. A central difference (or Sobel, ``kornia.filters.spatial_gradient``) straddles a depth
  edge at the pixels next to it and makes ``w_z`` accept the far side there, which bleeds colour across silhouettes;
  the paper uses clip-space depth derivatives of the rasterizer, Falcor's ``fwidth(z)`` (sum of the absolute
  derivatives of a 2x2 quad) times ``length(p - q)``.
- ``eps_z = depth_eps * |z(p)|`` is relative, 1e-3 by default, so float rounding of view depth on a surface facing
  the camera (zero gradient) never separates its pixels; Falcor uses ``max(fwidth z, 1e-8)``.
- ``w_n`` is evaluated as ``exp(sigma_n log max(n.n', tiny))`` inside the same clamped exponent, which never makes
  a denormal (``pow`` and repeated squaring do, and both are slow on CPUs).
- Background pixels (``depth = +inf``) get depth 0, gradient 0 and normal (0, 0, 1); a label (1 surface,
  2 background, 0 outside the image, which is what zero padding gives) sets the exponent to its floor -80 between a
  surface and the background or a pixel outside the image (a weight of 1.8e-35, zero for every sum here), and
  background pixels weight each other by luminance only.

:func:`edge_aware_average` is the tap loop that the a-trous passes and the spatial variance estimate share: for
each tap offset it reads strided views of the zero-padded inputs and accumulates ``w * value`` (and
``w^2 * variance``), processing the image in bands of rows so that the temporaries of a tap stay in cache
(1.2-1.5x faster in eager mode on a CPU than whole-image tensors at 720p). On CPU float32 tensors the same sums
run in the fused kernel of :mod:`denoise.native` (one pass over the image); the tensor loop is the reference.

References:
    C. Schied et al., "Spatiotemporal variance-guided filtering: real-time reconstruction for path-traced global
    illumination", HPG 2017; Falcor's SVGF render pass (``SVGFCommon.slang``, ``computeWeight``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields

import torch
import torch.nn.functional as F

from denoise import native

__all__ = [
    "BACKGROUND",
    "DIRECTIONS",
    "EXP_MIN",
    "SURFACE",
    "Guides",
    "depth_gradient",
    "edge_aware_average",
    "make_guides",
    "pad",
    "unit_vectors",
]

SURFACE = 1.0
BACKGROUND = 2.0
# every exponent is clamped to >= EXP_MIN before exp: torch's CPU exp is 25-60x slower for arguments below about
# -88, where the result is denormal; exp(-80) = 1.8e-35 is zero for every weighted sum here
EXP_MIN = -80.0
# the 12 tap directions (dy, dx) of a 5x5 kernel up to sign; Guides.slopes holds |grad z . (dx, dy)| for each
DIRECTIONS = tuple((dy, dx) for dy in range(3) for dx in range(-2, 3) if dy > 0 or dx > 0)
_DIRECTION_INDEX = {**{d: k for k, d in enumerate(DIRECTIONS)}, **{(-a, -b): k for k, (a, b) in enumerate(DIRECTIONS)}}
# eager tap loops work on bands of about this many pixels (a few hundred kB per temporary)
_BAND_PIXELS = 65536


@dataclass(frozen=True)
class Guides:
    """Per-pixel edge-stopping features of one frame (all ``(B, C, H, W)``, the filter's dtype).

    Attributes:
        depth: ``(B, 1, H, W)`` view-space z, 0 on background.
        gradient: ``(B, 2, H, W)`` ``(dz/dx, dz/dy)`` per pixel (one-sided, see the module docstring).
        normal: ``(B, 3, H, W)`` unit normals, ``(0, 0, 1)`` on background and where the normal was zero.
        label: ``(B, 1, H, W)`` :data:`SURFACE` or :data:`BACKGROUND`.
        depth_eps: ``(B, 1, H, W)`` the ``eps_z`` of the depth weight.
        slopes: ``(B, 12, H, W)`` ``|grad z . (dx, dy)|`` for the :data:`DIRECTIONS` of a 5x5 kernel, or None
            until the tensor path asks for it (:meth:`slope_table`; the native kernels need none).
    """

    depth: torch.Tensor
    gradient: torch.Tensor
    normal: torch.Tensor
    label: torch.Tensor
    depth_eps: torch.Tensor
    slopes: torch.Tensor | None = None

    def map(self, fn: Callable[[torch.Tensor], torch.Tensor]) -> Guides:
        """The guides with ``fn`` applied to every tensor (e.g. a crop or a reshape)."""
        return Guides(*(None if getattr(self, f.name) is None else fn(getattr(self, f.name)) for f in fields(self)))

    def slope_table(self) -> torch.Tensor:
        """``slopes``, made from the gradient on first use (and kept)."""
        if self.slopes is None:
            gx, gy = self.gradient[:, 0:1], self.gradient[:, 1:2]
            object.__setattr__(self, "slopes", torch.cat([(gx * dx + gy * dy).abs() for dy, dx in DIRECTIONS], dim=1))
        return self.slopes  # type: ignore[return-value]


def pad(x: torch.Tensor, p: int) -> torch.Tensor:
    """Zero-pad the last two dimensions by ``p`` on every side (label 0 then means outside the image)."""
    return F.pad(x, (p, p, p, p)) if p > 0 else x


def unit_vectors(v: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """``v / max(|v|, eps)`` over dimension 1 (zero vectors stay zero).

    Written as ``square().sum().sqrt()``: ``torch.linalg.vector_norm`` over the channels of an NCHW image is
    40x slower on a CPU (85 ms against 2 ms at 720p).

    Example:
        >>> unit_vectors(torch.tensor([[3.0, 0.0], [4.0, 0.0]]).view(1, 2, 1, 2))[0, :, 0].tolist()
        [[0.6000000238418579, 0.0], [0.800000011920929, 0.0]]
    """
    return v / v.square().sum(dim=1, keepdim=True).sqrt().clamp_min(eps)


def depth_gradient(depth: torch.Tensor, background: torch.Tensor) -> torch.Tensor:
    """Screen-space depth gradient: per axis, the one-sided difference of smaller magnitude.

    Only differences towards a neighbour inside the image and on a surface count; where neither side has one the
    gradient is 0.

    Args:
        depth: ``(B, 1, H, W)`` finite depth (background already replaced).
        background: ``(B, 1, H, W)`` bool, pixels where nothing is hit.

    Returns:
        ``(B, 2, H, W)`` ``(dz/dx, dz/dy)`` in depth units per pixel.

    Example:
        >>> z = torch.tensor([[[[1.0, 2.0, 3.0, 9.0]]]])
        >>> depth_gradient(z, torch.zeros_like(z, dtype=torch.bool))[0, 0, 0].tolist()
        [1.0, 1.0, 1.0, 6.0]
    """
    h, w = depth.shape[-2:]
    surface = (~background).to(depth.dtype)
    zp, sp = pad(depth, 1), pad(surface, 1)
    big = torch.finfo(depth.dtype).max
    out = []
    for fwd, bwd in (
        ((slice(1, h + 1), slice(2, w + 2)), (slice(1, h + 1), slice(0, w))),  # x: right, left
        ((slice(2, h + 2), slice(1, w + 1)), (slice(0, h), slice(1, w + 1))),  # y: down, up
    ):
        d_f = zp[..., fwd[0], fwd[1]] - depth
        d_b = depth - zp[..., bwd[0], bwd[1]]
        ok_f = (sp[..., fwd[0], fwd[1]] > 0) & ~background
        ok_b = (sp[..., bwd[0], bwd[1]] > 0) & ~background
        m_f = torch.where(ok_f, d_f.abs(), big)
        m_b = torch.where(ok_b, d_b.abs(), big)
        g = torch.where(m_f <= m_b, d_f, d_b)
        out.append(torch.where(ok_f | ok_b, g, torch.zeros_like(g)))
    return torch.cat(out, dim=1)


def make_guides(depth: torch.Tensor, normal: torch.Tensor, depth_eps: float = 1e-3) -> Guides:
    """Prepare the edge-stopping features of a frame.

    Args:
        depth: ``(B, 1, H, W)`` view-space z, ``+inf`` where nothing is hit (any non-finite value is background).
        normal: ``(B, 3, H, W)`` normals (normalised here). Either batch may be 1 (broadcast against the other).
        depth_eps: relative ``eps_z`` of the depth weight.

    Returns:
        The :class:`Guides`, in ``depth``'s floating dtype, every tensor of the common batch.

    Raises:
        ValueError: other shapes (channels, heights or widths that differ, batches that do not broadcast).

    Example:
        >>> g = make_guides(torch.tensor([[[[2.0, float("inf")]]]]), torch.tensor([[[[0.0, 0.0]], [[0.0, 0.0]],
        ...                 [[2.0, 0.0]]]]))
        >>> g.label.flatten().tolist(), g.depth.flatten().tolist(), g.normal[0, :, 0, 1].tolist()
        ([1.0, 2.0], [2.0, 0.0], [0.0, 0.0, 1.0])
    """
    bd, bn = depth.shape[0] if depth.ndim else -1, normal.shape[0] if normal.ndim else -1
    if (depth.ndim != 4 or depth.shape[1] != 1 or normal.ndim != 4 or normal.shape[1] != 3
            or depth.shape[2:] != normal.shape[2:] or (bd != bn and 1 not in (bd, bn))):  # fmt: skip
        raise ValueError(f"depth must be (B, 1, H, W) and normal (B, 3, H, W), a batch of 1 broadcast against the "
                         f"other; got {list(depth.shape)} and {list(normal.shape)}")  # fmt: skip
    b = bn if bd == 1 else bd
    depth, normal = depth.expand(b, *depth.shape[1:]), normal.expand(b, *normal.shape[1:])
    if native.usable(depth, normal):
        return Guides(*native.guides_native(depth, normal, depth_eps))
    dt = depth.dtype if depth.is_floating_point() else torch.float32
    background = ~torch.isfinite(depth)
    z = torch.where(background, torch.zeros((), dtype=dt, device=depth.device), depth.to(dt))
    n = normal.to(dt)
    length = n.square().sum(dim=1, keepdim=True).sqrt()
    up = torch.zeros_like(n)
    up[:, 2] = 1.0
    n = torch.where(background | (length < 1e-12), up, n / length.clamp_min(1e-12))
    label = torch.where(background, BACKGROUND, SURFACE).to(dt)
    grad = depth_gradient(z, background)
    eps = (depth_eps * z.abs()).clamp_min(torch.finfo(dt).tiny)
    return Guides(z, grad, n, label, eps)


def _check_average_inputs(
    values: torch.Tensor,
    guides: Guides,
    tap_stride: int,
    variance: torch.Tensor | None,
    lum: torch.Tensor | None,
    neg_inv_l: torch.Tensor | None,
    active: torch.Tensor | None,
) -> None:
    """The shapes :func:`edge_aware_average` accepts (ValueError naming the argument otherwise)."""
    if values.ndim != 4:
        raise ValueError(f"values must be (B, C, H, W), got {list(values.shape)}")
    b, _, h, w = values.shape
    gb = guides.depth.shape[0] if guides.depth.ndim == 4 else -1
    for name, ch in (("depth", 1), ("gradient", 2), ("normal", 3), ("label", 1), ("depth_eps", 1)):
        g = getattr(guides, name)
        if g.ndim != 4 or g.shape[1] != ch or tuple(g.shape[2:]) != (h, w) or g.shape[0] != gb or gb not in (1, b):
            raise ValueError(f"guides.{name} must be ({b} or 1, {ch}, {h}, {w}) like values {list(values.shape)} "
                             f"and the other guides, got {list(g.shape)}")  # fmt: skip
    for name, x in (("variance", variance), ("lum", lum), ("neg_inv_l", neg_inv_l)):
        if x is not None and tuple(x.shape) != (b, 1, h, w):
            raise ValueError(f"{name} must have shape {[b, 1, h, w]} like values, got {list(x.shape)}")
    if (lum is None) != (neg_inv_l is None):
        raise ValueError("lum and neg_inv_l come together (the luminance weight needs both)")
    if active is not None and (active.dtype != torch.bool or tuple(active.shape) != (h, w)):
        raise ValueError(f"active must be an ({h}, {w}) bool mask, got {active.dtype} {list(active.shape)}")
    if not isinstance(tap_stride, int) or tap_stride < 1:
        raise ValueError(f"tap_stride must be an int >= 1, got {tap_stride!r}")


def edge_aware_average(
    values: torch.Tensor,
    guides: Guides,
    taps: Sequence[tuple[int, int, float]],
    center: float,
    tap_stride: int = 1,
    depth_scale: float | torch.Tensor = 1.0,
    sigma_n: float = 128.0,
    variance: torch.Tensor | None = None,
    lum: torch.Tensor | None = None,
    neg_inv_l: torch.Tensor | None = None,
    band_rows: int | None = 0,
    active: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Edge-stopping weighted average of ``values`` over tap offsets (SVGF's weights; see the module docstring).

    For a tap at kernel offset ``(ky, kx)`` with kernel weight ``h`` the neighbour is ``q = p + tap_stride (kx, ky)``
    and its weight ``h w(p, q)`` with ``log w = -|z_p - z_q| / (depth_scale |grad z_p . (kx, ky)| + eps_z)
    + sigma_n log max(n_p . n_q, tiny) - |l_p - l_q| * neg_inv_l`` (the last term only with ``lum``), clamped to
    >= -80, and -80 where the labels differ. The centre has weight ``center``.

    Args:
        values: ``(B, C, H, W)`` averaged with the weights.
        guides: the frame's guides (of the batch of ``values``, or of batch 1 for every image of it).
        taps: ``(ky, kx, h)`` kernel offsets and weights, without the centre (none: the result is ``values``).
        center: kernel weight of the centre (its edge weight is 1).
        tap_stride: array pixels per kernel unit.
        depth_scale: ``sigma_z`` times the image pixels per kernel unit (a float or a 0-dim tensor).
        sigma_n: normal weight exponent.
        variance: ``(B, 1, H, W)`` averaged with squared weights and divided by the squared weight sum, or None.
        lum: ``(B, 1, H, W)`` luminance for the luminance weight, or None for none.
        neg_inv_l: ``(B, 1, H, W)`` ``-1 / (sigma_l sqrt(g3x3(Var)) + eps_l)``, with ``lum``.
        band_rows: rows per band; 0 picks about 64k pixels per band, None processes the image in one piece (for
            ``torch.compile``).
        active: ``(H, W)`` bool pixels whose result is needed, or None for all: each band is computed only over
            the columns between its first and last active pixel, and bands without one are skipped (where nothing
            is computed the output is ``values`` and ``variance``).

    Returns:
        ``(average, filtered_variance)``; the second is None without ``variance``.

    Raises:
        ValueError: inputs of other shapes: ``values`` must be 4-D, the guides of its height and width and of
            its batch or a batch of 1 (broadcast), ``variance``, ``lum`` and ``neg_inv_l`` of ``(B, 1, H, W)``
            (the last two together), ``tap_stride >= 1``.
    """
    _check_average_inputs(values, guides, tap_stride, variance, lum, neg_inv_l, active)
    b, c, h, w = values.shape
    if values.numel() == 0:
        return values.clone(), None if variance is None else variance.clone()
    if guides.depth.shape[0] != b:  # one frame's guides for every image of the batch
        guides = guides.map(lambda g: g.expand(b, *g.shape[1:]))
    gs = (guides.depth, guides.gradient, guides.normal, guides.label, guides.depth_eps)
    if (c > 0 and not torch.compiler.is_compiling() and native.usable(values, *gs, variance, lum, neg_inv_l)
            and (active is None or active.device.type == "cpu")):  # fmt: skip
        return native.edge_aware_native(
            values, *gs, taps, center, tap_stride, float(depth_scale), sigma_n, variance, lum, neg_inv_l, active
        )
    reach = max((max(abs(ky), abs(kx)) for ky, kx, _ in taps), default=0) * tap_stride
    parts = [values] + [x for x in (variance, lum) if x is not None]
    vp = pad(torch.cat(parts, dim=1) if len(parts) > 1 else values, reach)
    gp = pad(torch.cat([guides.depth, guides.normal, guides.label], dim=1), reach)
    scale = torch.as_tensor(depth_scale, dtype=values.dtype, device=values.device)
    if band_rows is None:
        rows = h
    else:
        rows = band_rows if band_rows > 0 else max(1, _BAND_PIXELS // max(1, b * w))
    out, vout = [], []
    for r0 in range(0, h, rows):
        r1 = min(h, r0 + rows)
        c0, c1 = 0, w
        if active is not None:
            cols = torch.nonzero(active[r0:r1].any(dim=0)).flatten()
            if cols.numel() == 0:
                out.append(values[..., r0:r1, :])
                vout.append(None if variance is None else variance[..., r0:r1, :])
                continue
            c0, c1 = int(cols[0]), int(cols[-1]) + 1

        def win(x: torch.Tensor, r0: int = r0, r1: int = r1, c0: int = c0, c1: int = c1) -> torch.Tensor:
            return x[..., r0:r1, c0:c1]

        z, lab, eps = win(guides.depth), win(guides.label), win(guides.depth_eps)
        n0, n1, n2 = win(guides.normal[:, 0:1]), win(guides.normal[:, 1:2]), win(guides.normal[:, 2:3])
        acc = win(values) * center
        wsum = torch.full_like(z, center)
        vacc = None if variance is None else win(variance) * (center * center)
        l_c = None if lum is None else win(lum)
        nil = None if neg_inv_l is None else win(neg_inv_l)
        for ky, kx, hk in taps:
            dy, dx = ky * tap_stride, kx * tap_stride
            tap = (
                slice(None),
                slice(None),
                slice(reach + r0 + dy, reach + r1 + dy),
                slice(reach + c0 + dx, reach + c1 + dx),
            )
            tg, tv = gp[tap], vp[tap]
            k = _DIRECTION_INDEX.get((ky, kx))
            if k is not None:
                slope = win(guides.slope_table()[:, k : k + 1])
            else:
                slope = torch.add(win(guides.gradient[:, 0:1]) * kx, win(guides.gradient[:, 1:2]), alpha=ky).abs_()
            # log w = sigma_n log(n.n') - |dz| / (scale |grad z . k| + eps) - |dl| / (sigma_l sqrt(var) + eps_l)
            e = (tg[:, 0:1] - z).abs_().div_(torch.addcmul(eps, slope, scale))
            dot = tg[:, 1:2] * n0
            dot.addcmul_(tg[:, 2:3], n1).addcmul_(tg[:, 3:4], n2)
            e = dot.clamp_(min=1e-30).log_().mul_(sigma_n).sub_(e)
            if l_c is not None and nil is not None:
                e.addcmul_((tv[:, -1:] - l_c).abs_(), nil)
            e.masked_fill_(tg[:, 4:5] != lab, EXP_MIN)
            wq = e.clamp_(min=EXP_MIN).exp_()
            acc.addcmul_(tv[:, :c], wq, value=hk)
            if vacc is not None:  # (var w) w: an infinite variance stays inf where w * w would underflow to 0
                vacc.addcmul_(tv[:, c : c + 1] * wq, wq, value=hk * hk)
            wsum.add_(wq, alpha=hk)
        o, vo = acc / wsum, None if vacc is None else vacc / (wsum * wsum)
        if (c0, c1) != (0, w):
            o = torch.cat([values[..., r0:r1, :c0], o, values[..., r0:r1, c1:]], dim=-1)
            if vo is not None and variance is not None:
                vo = torch.cat([variance[..., r0:r1, :c0], vo, variance[..., r0:r1, c1:]], dim=-1)
        out.append(o)
        vout.append(vo)
    avg = out[0] if len(out) == 1 else torch.cat(out, dim=-2)
    if variance is None:
        return avg, None
    var = vout[0] if len(vout) == 1 else torch.cat(vout, dim=-2)  # type: ignore[arg-type]
    return avg, var
