"""Spatiotemporal variance-guided filtering (SVGF) as a pure function of a frame and an explicit state.

One call of :func:`svgf` denoises one frame (Schied et al. 2017, Fig. 2):

1. *Demodulate*: subtract the emission of the first hit, divide by the albedo (:mod:`torchrt.channels`).
2. *Reproject* the previous colour history and moments along the motion vectors, testing each bilinear tap for
   depth, normal and mesh-id consistency (:mod:`denoise.reprojection`).
3. *Accumulate* colour and luminance moments temporally (exponential moving average) (:mod:`denoise.variance`);
   with ``reject_gradients`` the blend weight rises where the shading changed (:mod:`denoise.gradients`).
4. *Estimate the variance*: temporal from the moments, spatial (7x7) while the history is shorter than 4 frames.
5. *Filter*: ``iterations`` a-trous passes at strides 1, 2, 4, ... with variance-guided edge stopping
   (:mod:`denoise.filters`). The output of pass ``feedback_iteration`` (the first, as in the paper) becomes the next
   frame's colour history, so later frames accumulate an already smoothed signal.
6. *Remodulate*: multiply by the albedo, add the emission back.

All frame-to-frame data lives in the returned :class:`SVGFState` (no hidden module state): pass it to the next call,
or ``None`` to start a new sequence.

References:
    C. Schied, A. Kaplanyan, C. Wyman, A. Patney, C. R. A. Chaitanya, J. Burgess, S. Liu, C. Dachsbacher,
    A. Lefohn, M. Salvi, "Spatiotemporal variance-guided filtering: real-time reconstruction for path-traced
    global illumination", High Performance Graphics 2017. Falcor's ``SVGFPass`` (NVIDIA, open source) is the
    reference implementation whose defaults are noted beside each parameter.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from denoise.filters import atrous_step
from denoise.gradients import gradient_alpha, history_rejection
from denoise.guides import make_guides
from denoise.reprojection import reproject
from denoise.variance import accumulate, estimate_variance, luminance_moments, temporal_variance
from torchrt.channels import Frame, check_frame, demodulate_frame, luminance, remodulate_frame

__all__ = ["SVGFParams", "SVGFState", "svgf"]


@dataclass(frozen=True)
class SVGFParams:
    """Parameters of :func:`svgf`; defaults are the paper's unless marked otherwise.

    Attributes:
        alpha_color: smallest temporal blend weight of the colour (paper 0.2; Falcor 0.05).
        alpha_moments: smallest temporal blend weight of the moments (paper 0.2; Falcor 0.2).
        iterations: a-trous passes (paper 5; Falcor 4).
        feedback_iteration: the pass whose output becomes the colour history (paper and Falcor 1; 0 feeds back the
            unfiltered accumulated colour).
        sigma_z: depth weight scale (paper 1; Falcor 1).
        sigma_n: normal weight exponent (paper 128; Falcor 128).
        sigma_l: luminance weight scale in standard deviations (paper 4; Falcor 10).
        lum_eps: ``eps_l`` of the luminance weight (ours; Falcor adds 1e-10 to the variance under the square root).
        depth_eps: relative ``eps_z`` of the depth weight (ours; see :mod:`denoise.guides`).
        min_history: frames of history from which the temporal variance is trusted (paper 4; Falcor 4).
        variance_radius: radius of the spatial variance window (paper 3, 7x7; Falcor 3).
        max_history: cap of the history length (Falcor 32; the paper has none).
        depth_threshold: largest relative depth difference of a consistent reprojection tap (ours, see
            :mod:`denoise.reprojection`).
        normal_threshold: smallest normal dot product of a consistent reprojection tap (ours).
        albedo_eps: albedo below which a channel is not demodulated (ours).
        reject_gradients: drop history where the shading changed (:mod:`denoise.gradients`, after A-SVGF;
            ours, off in the paper's SVGF).
        gradient_radius: window radius of the change estimate (2: 5x5).
        gradient_k: noise threshold of the change estimate, in standard deviations.
        compile: run the a-trous passes through ``torch.compile``; None reads ``DENOISE_COMPILE``.
    """

    alpha_color: float = 0.2
    alpha_moments: float = 0.2
    iterations: int = 5
    feedback_iteration: int = 1
    sigma_z: float = 1.0
    sigma_n: float = 128.0
    sigma_l: float = 4.0
    lum_eps: float = 1e-4
    depth_eps: float = 1e-3
    min_history: float = 4.0
    variance_radius: int = 3
    max_history: float = 32.0
    depth_threshold: float = 0.1
    normal_threshold: float = 0.9
    albedo_eps: float = 1e-3
    reject_gradients: bool = False
    gradient_radius: int = 2
    gradient_k: float = 2.0
    compile: bool | None = None

    def __post_init__(self) -> None:
        for name in ("alpha_color", "alpha_moments"):
            a = getattr(self, name)
            if not 0.0 < a <= 1.0:
                raise ValueError(f"{name} must lie in (0, 1], got {a}")
        if self.iterations < 0:
            raise ValueError(f"iterations must be >= 0, got {self.iterations}")
        if not 0 <= self.feedback_iteration <= self.iterations:
            raise ValueError(
                f"feedback_iteration must lie in [0, iterations={self.iterations}], got {self.feedback_iteration}"
            )
        for name in ("sigma_z", "sigma_l", "lum_eps", "depth_eps", "max_history"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.sigma_n < 0 or self.variance_radius < 0 or self.gradient_radius < 0 or self.gradient_k < 0:
            raise ValueError("sigma_n, variance_radius, gradient_radius and gradient_k must be >= 0")

    @classmethod
    def falcor(cls, **overrides: object) -> SVGFParams:
        """Falcor's ``SVGFPass`` defaults: colour alpha 0.05, 4 iterations, ``phiColor`` (sigma_l) 10."""
        values: dict[str, object] = {"alpha_color": 0.05, "iterations": 4, "sigma_l": 10.0}
        values.update(overrides)
        return cls(**values)  # type: ignore[arg-type]


@dataclass(frozen=True)
class SVGFState:
    """What SVGF carries from one frame to the next (all ``(B, C, H, W)``).

    Attributes:
        illumination: ``(B, 3, H, W)`` colour history: demodulated illumination after the feedback pass.
        moments: ``(B, 2, H, W)`` accumulated luminance moments ``(E[l], E[l^2])``.
        history_len: ``(B, 1, H, W)`` frames accumulated per pixel (float).
        depth: ``(B, 1, H, W)`` the frame's depth, for the next reprojection.
        normal: ``(B, 3, H, W)`` the frame's normals.
        mesh_id: ``(B, 1, H, W)`` the frame's mesh ids, or None when the frame had none.
    """

    illumination: torch.Tensor
    moments: torch.Tensor
    history_len: torch.Tensor
    depth: torch.Tensor
    normal: torch.Tensor
    mesh_id: torch.Tensor | None


def svgf(
    frame: Frame, state: SVGFState | None = None, params: SVGFParams | None = None
) -> tuple[torch.Tensor, SVGFState]:
    """Denoise one frame of a sequence with SVGF (see the module docstring for the steps).

    Args:
        frame: channels ``color``, ``depth`` and ``normal`` (required); ``albedo``, ``emission``, ``mesh_id`` and
            ``motion`` (optional: no demodulation, no emission, no id test, zero motion when absent).
        state: the state returned for the previous frame, or None for the first frame of a sequence.
        params: :class:`SVGFParams` (paper defaults when None).

    Returns:
        ``(color, state)``: the ``(B, 3, H, W)`` denoised radiance and the state for the next frame.

    Raises:
        ValueError: the frame breaks the channel contract (:func:`~torchrt.channels.check_frame`), or the state has
            another batch or size than the frame.

    References:
        Schied et al. 2017.

    Example:
        >>> f = {"color": torch.full((1, 3, 8, 8), 0.5), "depth": torch.ones(1, 1, 8, 8),
        ...      "normal": torch.ones(1, 3, 8, 8)}
        >>> out, state = svgf(f)
        >>> out, state = svgf(f, state)
        >>> torch.allclose(out, f["color"]), state.history_len.max().item()
        (True, 2.0)
    """
    p = SVGFParams() if params is None else params
    b, h, w = check_frame(frame, required=("color", "depth", "normal"))
    illum = demodulate_frame(frame, p.albedo_eps)
    dt = illum.dtype
    depth, normal = frame["depth"], frame["normal"].to(dt)
    mesh_id = frame.get("mesh_id")
    guides = make_guides(depth, normal, p.depth_eps)
    moments = luminance_moments(illum)

    if state is None:
        hist_c, hist_m = illum, moments
        hist_len = torch.zeros(b, 1, h, w, dtype=dt, device=illum.device)
    else:
        if tuple(state.illumination.shape) != (b, 3, h, w):
            raise ValueError(
                f"state is for frames of (B, H, W) = {[state.illumination.shape[i] for i in (0, 2, 3)]} but the frame "
                f"has {[b, h, w]}; pass state=None to start a new sequence"
            )
        motion = frame["motion"].to(dt) if "motion" in frame else torch.zeros(b, 2, h, w, dtype=dt, device=illum.device)
        rp = reproject(
            torch.cat([state.illumination, state.moments], dim=1).to(dt),
            state.history_len.to(dt),
            motion,
            depth,
            normal,
            state.depth,
            state.normal,
            mesh_id,
            state.mesh_id,
            p.depth_threshold,
            p.normal_threshold,
        )
        hist_c, hist_m, hist_len = rp.history[:, :3], rp.history[:, 3:], rp.history_len

    alpha_c: float | torch.Tensor = p.alpha_color
    alpha_m: float | torch.Tensor = p.alpha_moments
    if p.reject_gradients and state is not None:
        lam = history_rejection(moments[:, :1], luminance(hist_c, dim=1, keepdim=True), temporal_variance(hist_m),
                                rp.valid, p.gradient_radius, p.gradient_k)  # fmt: skip
        alpha_c, alpha_m = gradient_alpha(p.alpha_color, lam), gradient_alpha(p.alpha_moments, lam)
    color, moments, n = accumulate(illum, moments, hist_c, hist_m, hist_len, alpha_c, alpha_m, p.max_history)
    variance = estimate_variance(moments, n, guides, p.min_history, p.variance_radius, p.sigma_z, p.sigma_n)

    x, history = color, color
    for i in range(p.iterations):
        x, variance = atrous_step(x, variance, guides, 2**i, p.sigma_z, p.sigma_n, p.sigma_l, p.lum_eps, p.compile)
        if i + 1 == p.feedback_iteration:
            history = x
    out = remodulate_frame(x, frame, p.albedo_eps)
    return out, SVGFState(history, moments, n, depth, normal, mesh_id)
