"""The channel contract: what a render holds, and the few definitions every reader of it shares.

A render is a mapping from channel names to ``(B, C, H, W)`` floating-point tensors
(:class:`RenderOutput` holds one image, ``B = 1``). The names and widths are fixed here, and the
renderer, the EXR writer and reader (:mod:`torchrt.io`) and the denoisers (``denoise``) all read
them from this module, so frames from any renderer that writes the same layers work everywhere:

=====================  ===  ========================================================================================
channel                 C   meaning
=====================  ===  ========================================================================================
``color``               3   linear radiance of the pixel (Rec. 709 primaries): the Monte Carlo estimate
``albedo``              3   reflectance of the first hit (0 where nothing is hit)
``normal``              3   world-space unit shading normal of the first hit, facing the camera (0 on a miss)
``depth``               1   view-space z of the first hit, ``+inf`` where nothing is hit
``position``            3   world-space position of the first hit (0 on a miss)
``mesh_id``             1   id of the *shape* hit first (a triangle mesh or an analytic sphere: its index among
                            the scene's shapes, in scene-file order), ``-1`` for the background; the name is the
                            one renderers and denoisers use, although spheres have ids too
``emission``            3   radiance emitted by the first hit itself (lights seen directly)
``motion``              2   pixels from this frame to the previous one (below)
``variance``            3   estimated variance of the pixel mean (from the samples, float64 statistics)
``relative_variance``   3   ``variance / (mean^2 + 0.01)``
``moments``             2   per-pixel means of the samples' luminance and squared luminance (SVGF's moments)
``spp``                 1   samples taken in the pixel
``nonfinite``           3   samples of the pixel whose colour came out NaN or infinite, per colour channel; such
                            a sample is dropped whole (it adds black) and counted here
=====================  ===  ========================================================================================

Pixel coordinates: pixel ``(i, j)`` (row ``i``, column ``j``) has its centre at
``(x, y) = (j + 0.5, i + 0.5)``; ``motion`` channel 0 is x (columns, EXR ``motion.X``) and channel
1 is y (rows, ``motion.Y``), and the surface seen at ``xy`` in this frame was seen at
``prev_xy = xy + motion`` in the previous one. Channels that a renderer does not make are absent,
never filled with zeros.

Image sizes follow the tensors: functions take ``height`` before ``width``, as in
``(B, C, H, W)``. Resolutions that users write (``--resolution 640x480``, a scene file's
``resolution: [640, 480]``, ``PerspectiveCamera(width=..., height=...)``) are width first, as in
Mitsuba.

What a denoiser filters. Emitters seen directly are bright and sharp, and their radiance
``emission`` is known without noise, so it is subtracted before filtering and added back
afterwards; the rest is demodulated by the albedo (Schied et al. 2017, Sec. 4.1, after Zimmer et
al. 2015): the filters average *illumination* ``(color - emission) / albedo``, which is smooth
across texture edges, and texture detail comes back unblurred when the result is multiplied by
the albedo again. Where an albedo channel is at most ``eps`` (black surfaces, background) the
colour passes through as if the albedo were 1.

References:
    C. Schied et al., "Spatiotemporal variance-guided filtering: real-time reconstruction for
    path-traced global illumination", High Performance Graphics 2017.
    H. Zimmer et al., "Path-space motion estimation and decomposition for robust animation
    filtering", EGSR 2015.
    ITU-R BT.709 (the luminance weights).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping

import torch

__all__ = [
    "CHANNELS",
    "LUMINANCE_WEIGHTS",
    "Frame",
    "RenderOutput",
    "check_frame",
    "demodulate",
    "demodulate_frame",
    "lanes_to_image",
    "luminance",
    "remodulate",
    "remodulate_frame",
]

#: Channel names and their widths. Integrators fill the ones they make; absent ones are absent.
CHANNELS: dict[str, int] = {
    "color": 3, "albedo": 3, "normal": 3, "depth": 1, "position": 3, "mesh_id": 1,
    "emission": 3, "motion": 2, "variance": 3, "relative_variance": 3, "moments": 2, "spp": 1, "nonfinite": 3,
}  # fmt: skip

#: Rec. 709 luminance of linear RGB.
LUMINANCE_WEIGHTS = (0.2126, 0.7152, 0.0722)

#: A frame: channel name to (B,C,H,W) tensor (a RenderOutput, a dict read from an EXR, ...).
Frame = Mapping[str, torch.Tensor]

# Channels that must be finite everywhere; depth and position have their own rules.
_FINITE = ("color", "albedo", "normal", "mesh_id", "emission", "motion", "variance", "relative_variance",
           "moments", "spp", "nonfinite")  # fmt: skip


def luminance(rgb: torch.Tensor, dim: int = -1, keepdim: bool = False) -> torch.Tensor:
    """Rec. 709 luminance ``0.2126 r + 0.7152 g + 0.0722 b`` of linear RGB along ``dim``.

    Args:
        rgb: linear RGB with 3 entries along ``dim``: (N,3) lanes (``dim=-1``) or (B,3,H,W)
            images (``dim=1``).
        dim: the colour axis.
        keepdim: keep it (with size 1).

    Example:
        >>> luminance(torch.ones(2, 3)).tolist()
        [1.0, 1.0]
        >>> luminance(torch.ones(1, 3, 2, 2), dim=1, keepdim=True).shape
        torch.Size([1, 1, 2, 2])
    """
    r, g, b = (rgb.narrow(dim, c, 1) for c in range(3))
    lum = LUMINANCE_WEIGHTS[0] * r + LUMINANCE_WEIGHTS[1] * g + LUMINANCE_WEIGHTS[2] * b
    return lum if keepdim else lum.squeeze(dim)


def lanes_to_image(x: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Flat lanes (H*W,) or (H*W,C) in raster order to a (1,C,H,W) image.

    Example:
        >>> lanes_to_image(torch.arange(6.0), 2, 3)[0, 0].tolist()
        [[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]]
    """
    if x.ndim == 1:
        x = x[:, None]
    return x.reshape(height, width, -1).permute(2, 0, 1).unsqueeze(0).contiguous()


class RenderOutput(Mapping[str, torch.Tensor]):
    """A read-only mapping from channel name to a (1,C,H,W) tensor of the contract.

    ``info`` says how the image was made where the renderer knows it (a read-only mapping):
    ``shading`` (which path tracer ran: ``fused``, ``staged`` or ``tensor``), ``accel`` (the ray
    queries: ``native`` or ``tensor``) and ``nonfinite`` (the samples dropped for a NaN or infinite
    colour, per channel R, G, B, over the image).

    Raises:
        ValueError: an unknown channel name, or a tensor of the wrong shape.

    Example:
        >>> out = RenderOutput({"color": torch.zeros(1, 3, 2, 2)})
        >>> list(out), out["color"].shape
        (['color'], torch.Size([1, 3, 2, 2]))
    """

    def __init__(self, channels: Mapping[str, torch.Tensor], info: Mapping[str, object] | None = None) -> None:
        for name, t in channels.items():
            if name not in CHANNELS:
                raise ValueError(f"unknown channel {name!r}; known channels: {', '.join(CHANNELS)}")
            if t.ndim != 4 or t.shape[0] != 1 or t.shape[1] != CHANNELS[name]:
                raise ValueError(f"channel {name!r} must be (1,{CHANNELS[name]},H,W), got {list(t.shape)}")
        self._channels = dict(channels)
        self._info = dict(info or {})

    @property
    def info(self) -> Mapping[str, object]:
        """How the image was made (``shading``, ``accel``, ``nonfinite``; empty where unknown)."""
        return dict(self._info)

    def with_info(self, **info: object) -> RenderOutput:
        """The same channels with ``info`` entries added (or replaced)."""
        return RenderOutput(self._channels, {**self._info, **info})

    def __getitem__(self, name: str) -> torch.Tensor:
        return self._channels[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._channels)

    def __len__(self) -> int:
        return len(self._channels)

    def __repr__(self) -> str:
        shape = next(iter(self._channels.values())).shape if self._channels else ()
        return f"RenderOutput({', '.join(self._channels)}; {tuple(shape[2:])})"


def _all_finite(x: torch.Tensor) -> bool:
    """Whether every value of ``x`` is finite, by one sum (NaN and inf propagate into it).

    The elementwise test runs only when the sum is not finite (a NaN or inf, or an overflow of the sum itself).
    """
    if bool(torch.isfinite(x.sum())):
        return True
    return bool(torch.isfinite(x).all())


def check_frame(frame: Frame, required: Iterable[str] = ("color",)) -> tuple[int, int, int]:
    """Validate a frame against the channel contract and return its ``(B, H, W)``.

    Every known channel that is present must be a 4D tensor ``(B, C, H, W)`` with the contract's
    width and the batch and size of ``color`` (or of the first channel when there is no colour).
    ``mesh_id`` may be an integer tensor; every other channel must be floating point. ``depth``
    may be ``+inf`` (nothing hit) but never NaN or ``-inf``; ``position`` may be non-finite only
    where ``depth`` is ``+inf``; every other channel must be finite. Unknown names are ignored.

    Args:
        frame: mapping of channel name to tensor.
        required: channels that must be present.

    Returns:
        ``(B, H, W)`` of the frame.

    Raises:
        ValueError: a required channel is missing, a tensor has the wrong rank, width, dtype or
            size, or holds NaN or inf where the contract forbids it; the message names the channel.

    Example:
        >>> check_frame({"color": torch.zeros(1, 3, 4, 5), "depth": torch.full((1, 1, 4, 5), float("inf"))})
        (1, 4, 5)
        >>> check_frame({"color": torch.zeros(1, 4, 4, 5)})
        Traceback (most recent call last):
        ...
        ValueError: channel 'color' must have 3 channels, shape (B, 3, H, W); got shape [1, 4, 4, 5]
    """
    if not isinstance(frame, Mapping):
        raise ValueError(f"a frame must be a mapping of channel names to tensors, got {type(frame).__name__}")
    missing = [name for name in required if name not in frame]
    if missing:
        present = ", ".join(sorted(frame)) or "none"
        raise ValueError(f"frame lacks required channel(s) {', '.join(missing)}; present: {present}")
    known = [name for name in CHANNELS if name in frame]
    if not known:
        present = ", ".join(sorted(frame)) or "none"
        raise ValueError(f"frame has none of the contract's channels ({', '.join(CHANNELS)}); present: {present}")
    ref_name = "color" if "color" in frame else known[0]
    for name in known:
        x = frame[name]
        c = CHANNELS[name]
        if not isinstance(x, torch.Tensor):
            raise ValueError(f"channel {name!r} must be a torch.Tensor, got {type(x).__name__}")
        if x.ndim != 4 or x.shape[1] != c:
            raise ValueError(
                f"channel {name!r} must have {c} channel{'s' if c > 1 else ''}, shape (B, {c}, H, W); "
                f"got shape {list(x.shape)}"
            )
        integer_id = name == "mesh_id" and not x.is_complex() and x.dtype != torch.bool
        if not x.is_floating_point() and not integer_id:
            raise ValueError(f"channel {name!r} must be a floating-point tensor, got {x.dtype}")
    ref = frame[ref_name]
    b, h, w = ref.shape[0], ref.shape[2], ref.shape[3]
    for name in known:
        x = frame[name]
        if (x.shape[0], x.shape[2], x.shape[3]) != (b, h, w):
            raise ValueError(
                f"channel {name!r} has batch and size {[x.shape[0], x.shape[2], x.shape[3]]} (B, H, W) but "
                f"{ref_name!r} has {[b, h, w]}; all channels of a frame must agree"
            )
        if x.device != ref.device:
            raise ValueError(f"channel {name!r} is on {x.device} but {ref_name!r} is on {ref.device}")
    for name in _FINITE:
        if name in frame and frame[name].is_floating_point() and not _all_finite(frame[name]):
            raise ValueError(f"channel {name!r} has non-finite values (NaN or inf)")
    if "depth" in frame:
        z = frame["depth"]
        low = z.min() if z.numel() else torch.zeros(())  # NaN if any value is NaN, -inf if any is -inf
        if bool(torch.isnan(low)) or bool(torch.isneginf(low)):
            raise ValueError("channel 'depth' has NaN or -inf values (use +inf where nothing is hit)")
    if "position" in frame:
        bad = ~torch.isfinite(frame["position"]).all(dim=1, keepdim=True)
        if "depth" in frame:
            bad = bad & ~torch.isposinf(frame["depth"])
        if bool(bad.any()):
            raise ValueError("channel 'position' has non-finite values where 'depth' is finite (a surface was hit)")
    return b, h, w


def demodulate(color: torch.Tensor, albedo: torch.Tensor, eps: float = 1e-3) -> torch.Tensor:
    """Illumination ``color / albedo`` per channel where ``albedo > eps``; ``color`` itself elsewhere.

    Args:
        color: ``(B, 3, H, W)`` radiance (usually with the emission already subtracted).
        albedo: ``(B, 3, H, W)`` first-hit albedo.
        eps: albedo channels at most ``eps`` are treated as 1 (black surfaces, background).

    Returns:
        ``(B, 3, H, W)`` illumination; :func:`remodulate` with the same ``albedo`` and ``eps`` inverts it.

    Example:
        >>> demodulate(torch.tensor([0.2, 0.5, 0.3]).view(1, 3, 1, 1), torch.tensor([0.5, 1.0, 0.0]).view(1, 3, 1, 1))
        tensor([[[[0.4000]],
        <BLANKLINE>
                 [[0.5000]],
        <BLANKLINE>
                 [[0.3000]]]])
    """
    keep = albedo > eps
    return torch.where(keep, color / torch.where(keep, albedo, torch.ones_like(albedo)), color)


def remodulate(illumination: torch.Tensor, albedo: torch.Tensor, eps: float = 1e-3) -> torch.Tensor:
    """Colour ``illumination * albedo`` where ``albedo > eps``, ``illumination`` elsewhere (Schied et al. 2017)."""
    return torch.where(albedo > eps, illumination * albedo, illumination)


def demodulate_frame(frame: Frame, eps: float = 1e-3) -> torch.Tensor:
    """The illumination the filters see: ``(color - emission) / albedo`` (see the module docstring).

    ``emission`` and ``albedo`` are optional: without emission nothing is subtracted, without
    albedo nothing is divided. ``color - emission`` is clamped at 0: radiance is non-negative, and
    rounding can leave a tiny negative remainder on a light.

    Args:
        frame: a frame with at least ``color``.
        eps: albedo threshold of :func:`demodulate`.

    Returns:
        ``(B, 3, H, W)`` illumination; :func:`remodulate_frame` inverts it (up to the clamp).
    """
    color = frame["color"]
    if "emission" in frame:
        color = (color - frame["emission"].to(color.dtype)).clamp_min(0.0)
    if "albedo" in frame:
        color = demodulate(color, frame["albedo"].to(color.dtype), eps)
    return color


def remodulate_frame(illumination: torch.Tensor, frame: Frame, eps: float = 1e-3) -> torch.Tensor:
    """Colour from filtered illumination: ``illumination * albedo + emission`` (the inverse of demodulate_frame).

    Example:
        >>> f = {"color": torch.full((1, 3, 2, 2), 0.7), "albedo": torch.full((1, 3, 2, 2), 0.5),
        ...      "emission": torch.full((1, 3, 2, 2), 0.2)}
        >>> torch.allclose(remodulate_frame(demodulate_frame(f), f), f["color"])
        True
    """
    out = illumination
    if "albedo" in frame:
        out = remodulate(out, frame["albedo"].to(out.dtype), eps)
    if "emission" in frame:
        out = out + frame["emission"].to(out.dtype)
    return out
