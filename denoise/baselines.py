"""The denoisers of the study behind one interface, and a registry of them by name.

Every method is a small class: construct it with its options, call it on the frames of a sequence in order
(``method(frame) -> (B, 3, H, W)`` radiance), and call ``reset()`` between sequences. The temporal methods keep
their state in the instance (the functions underneath are pure; :func:`denoise.svgf.svgf` takes and returns it);
a frame of another size than the previous one starts a new sequence.
:func:`run` maps a method over an iterable of frames.

======================  ==========================================================================================
name                    what it does
======================  ==========================================================================================
``"noisy"``             the input colour, unchanged
``"temporal"``          reprojection plus temporal accumulation of the demodulated colour, no spatial filter
``"atrous"``            SVGF's a-trous passes on each frame alone, with the spatial (7x7) variance estimate
``"bilateral"``         SEED's variance-driven joint bilateral cleanup on each frame alone
``"svgf"``              the full SVGF pipeline (:func:`denoise.svgf.svgf`)
``"asvgf"``             SVGF with history rejection from temporal gradients (:mod:`denoise.gradients`)
``"oidn"``              Intel Open Image Denoise per frame (``pyoidn``: colour, albedo, normal, HDR)
``"temporal_oidn"``     temporal-then-spatial: SVGF's reprojected accumulation (with gradient rejection) feeding
                        OIDN with the albedo and normal guides
======================  ==========================================================================================

References:
    C. Schied et al., "Spatiotemporal variance-guided filtering", HPG 2017; C. Barré-Brisebois et al.,
    "Hybrid rendering for real-time ray tracing", Ray Tracing Gems 2019, ch. 25; A. T. Áfra, "Intel Open Image
    Denoise", 2024 (https://www.openimagedenoise.org).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Protocol

import torch

from denoise.filters import atrous, bilateral_guide, variance_bilateral
from denoise.guides import make_guides, unit_vectors
from denoise.reprojection import reproject
from denoise.svgf import SVGFParams, SVGFState, svgf
from denoise.variance import accumulate, luminance_moments, spatial_variance
from torchrt.channels import LUMINANCE_WEIGHTS, Frame, check_frame, demodulate_frame, remodulate_frame

__all__ = [
    "ASVGF",
    "METHODS",
    "OIDN",
    "SVGF",
    "Atrous",
    "Bilateral",
    "Method",
    "Noisy",
    "Temporal",
    "TemporalOIDN",
    "make_method",
    "run",
]

_LUMA2 = tuple(w * w for w in LUMINANCE_WEIGHTS)  # the variance of a weighted sum of uncorrelated channels


class Method(Protocol):
    """A denoiser of frame sequences: ``reset()`` starts a sequence, ``method(frame)`` denoises the next frame."""

    name: str

    def reset(self) -> None:
        """Forget the previous frames."""

    def __call__(self, frame: Frame) -> torch.Tensor:
        """The ``(B, 3, H, W)`` denoised colour of ``frame``."""
        ...


class Noisy:
    """The input colour itself (the error every denoiser must beat)."""

    name = "noisy"

    def reset(self) -> None:
        """Nothing to forget."""

    def __call__(self, frame: Frame) -> torch.Tensor:
        """``frame["color"]``, after validating the frame."""
        check_frame(frame)
        return frame["color"]


class Temporal:
    """Reprojection and temporal accumulation only (the first half of SVGF, no spatial filter).

    Args:
        alpha: smallest blend weight of the moving average (SVGF's 0.2).
        depth_threshold: reprojection depth test (relative).
        normal_threshold: reprojection normal test (dot product).
        albedo_eps: demodulation threshold.
    """

    name = "temporal"

    def __init__(
        self, alpha: float = 0.2, depth_threshold: float = 0.1, normal_threshold: float = 0.9, albedo_eps: float = 1e-3
    ) -> None:
        self.alpha, self.depth_threshold, self.normal_threshold, self.albedo_eps = (
            alpha,
            depth_threshold,
            normal_threshold,
            albedo_eps,
        )
        self.reset()

    def reset(self) -> None:
        """Start a new sequence."""
        self._state: tuple[torch.Tensor, ...] | None = None

    def __call__(self, frame: Frame) -> torch.Tensor:
        """Accumulate ``frame`` into the history and return the remodulated accumulated colour."""
        b, h, w = check_frame(frame, required=("color", "depth", "normal"))
        illum = demodulate_frame(frame, self.albedo_eps)
        dt = illum.dtype
        depth, normal, mesh_id = frame["depth"], frame["normal"].to(dt), frame.get("mesh_id")
        if self._state is None or self._state[0].shape != illum.shape:
            hist, hist_len = illum, torch.zeros(b, 1, h, w, dtype=dt, device=illum.device)
        else:
            prev, prev_len, prev_depth, prev_normal, prev_id = self._state
            motion = frame["motion"].to(dt) if "motion" in frame else torch.zeros_like(illum[:, :2])
            rp = reproject(
                prev,
                prev_len,
                motion,
                depth,
                normal,
                prev_depth,
                prev_normal,
                mesh_id,
                prev_id,
                self.depth_threshold,
                self.normal_threshold,
            )
            hist, hist_len = rp.history, rp.history_len
        zero_m = torch.zeros_like(illum[:, :2])
        color, _, n = accumulate(illum, zero_m, hist, zero_m, hist_len, self.alpha, self.alpha)
        self._state = (color, n, depth, normal, mesh_id)
        return remodulate_frame(color, frame, self.albedo_eps)


class Atrous:
    """SVGF's a-trous filter on one frame at a time, with the spatial variance estimate (no temporal part).

    Args:
        params: the :class:`~denoise.svgf.SVGFParams` whose filter settings are used (iterations, sigmas,
            variance radius, epsilons, compile).
    """

    name = "atrous"

    def __init__(self, params: SVGFParams | None = None) -> None:
        self.params = SVGFParams() if params is None else params

    def reset(self) -> None:
        """Nothing to forget."""

    def __call__(self, frame: Frame) -> torch.Tensor:
        """Filter ``frame`` spatially."""
        check_frame(frame, required=("color", "depth", "normal"))
        p = self.params
        illum = demodulate_frame(frame, p.albedo_eps)
        guides = make_guides(frame["depth"], frame["normal"].to(illum.dtype), p.depth_eps)
        var = spatial_variance(luminance_moments(illum), guides, p.variance_radius, p.sigma_z, p.sigma_n)
        out, _ = atrous(illum, var, guides, p.iterations, p.sigma_z, p.sigma_n, p.sigma_l, p.lum_eps, p.compile)
        return remodulate_frame(out, frame, p.albedo_eps)


class Bilateral:
    """SEED-style variance-driven joint bilateral filter on one frame at a time.

    The variance is the frame's ``variance`` channel (variance of the pixel mean) converted to the luminance of the
    demodulated illumination, ``sum_c k_c^2 Var_c / a_c^2`` (channels taken as uncorrelated), or, without that
    channel, the spatial 7x7 estimate of SVGF.

    Args:
        sigma_min: spatial sigma of a noise-free pixel.
        sigma_max: largest spatial sigma.
        gain: sigma per unit relative standard deviation.
        sigma_normal: range sigma on normals.
        sigma_depth: range sigma on relative depth.
        sigma_albedo: range sigma on albedo.
        albedo_eps: demodulation threshold.
    """

    name = "bilateral"

    def __init__(
        self,
        sigma_min: float = 0.5,
        sigma_max: float = 3.0,
        gain: float = 1.5,
        sigma_normal: float = 0.2,
        sigma_depth: float = 0.05,
        sigma_albedo: float = 0.1,
        albedo_eps: float = 1e-3,
    ) -> None:
        self.sigma_min, self.sigma_max, self.gain = sigma_min, sigma_max, gain
        self.sigma_normal, self.sigma_depth, self.sigma_albedo = sigma_normal, sigma_depth, sigma_albedo
        self.albedo_eps = albedo_eps

    def reset(self) -> None:
        """Nothing to forget."""

    def __call__(self, frame: Frame) -> torch.Tensor:
        """Filter ``frame`` spatially."""
        check_frame(frame, required=("color", "depth", "normal"))
        illum = demodulate_frame(frame, self.albedo_eps)
        dt = illum.dtype
        albedo = frame["albedo"].to(dt) if "albedo" in frame else None
        if "variance" in frame:
            v = frame["variance"].to(dt)
            if albedo is not None:
                a = torch.where(albedo > self.albedo_eps, albedo, torch.ones_like(albedo))
                v = v / (a * a)
            var = sum(k * v[:, c : c + 1] for c, k in enumerate(_LUMA2))
        else:
            guides = make_guides(frame["depth"], frame["normal"].to(dt))
            var = spatial_variance(luminance_moments(illum), guides)
        guide = bilateral_guide(
            frame["normal"].to(dt), frame["depth"], albedo, self.sigma_normal, self.sigma_depth, self.sigma_albedo
        )
        out = variance_bilateral(illum, var, guide, self.sigma_min, self.sigma_max, self.gain)
        return remodulate_frame(out, frame, self.albedo_eps)


class SVGF:
    """The full SVGF pipeline (:func:`denoise.svgf.svgf`) with its state kept between calls.

    Args:
        params: :class:`~denoise.svgf.SVGFParams` (paper defaults when None).
    """

    name = "svgf"

    def __init__(self, params: SVGFParams | None = None) -> None:
        self.params = SVGFParams() if params is None else params
        self.reset()

    def reset(self) -> None:
        """Start a new sequence."""
        self.state: SVGFState | None = None

    def __call__(self, frame: Frame) -> torch.Tensor:
        """Denoise the next frame of the sequence."""
        if self.state is not None and self.state.illumination.shape[-2:] != frame["color"].shape[-2:]:
            self.state = None
        out, self.state = svgf(frame, self.state, self.params)
        return out


class OIDN:
    """Intel Open Image Denoise on each frame (``pyoidn``), with albedo and normal when the frame has them.

    The colour is denoised as HDR (clamped at 0), albedo clamped to [0, 1], normals normalised (zero on
    background); ``clean_aux=False`` lets OIDN prefilter the auxiliary images. Runs on the tensors' device (CPU or
    CUDA).

    Args:
        quality: ``"high"`` (default), ``"balanced"`` or ``"fast"``.
        clean_aux: the albedo and normal are noise-free (skips OIDN's prefiltering of them).

    Raises:
        ImportError: on first use, when ``pyoidn`` is not installed.
    """

    name = "oidn"
    QUALITIES = ("high", "balanced", "fast")

    def __init__(self, quality: str = "high", clean_aux: bool = False) -> None:
        if quality not in self.QUALITIES:
            raise ValueError(f"unknown OIDN quality {quality!r}; available: {', '.join(self.QUALITIES)}")
        self.quality, self.clean_aux = quality, clean_aux

    def reset(self) -> None:
        """Nothing to forget."""

    def __call__(self, frame: Frame) -> torch.Tensor:
        """Denoise ``frame["color"]`` with OIDN's RT filter."""
        try:
            import pyoidn
        except ImportError as err:
            raise ImportError(
                "the 'oidn' method needs Intel Open Image Denoise's Python bindings: pip install 'pyoidn>=2.5' "
                "(or the project's extra: pip install 'torchrt[oidn]')"
            ) from err
        check_frame(frame)
        color = frame["color"]
        albedo = frame["albedo"].float().clamp(0.0, 1.0) if "albedo" in frame else None
        normal = None
        if albedo is not None and "normal" in frame:  # OIDN takes a normal only together with an albedo
            normal = unit_vectors(frame["normal"].float())

        def hwc(x: torch.Tensor, i: int) -> torch.Tensor:
            return x[i].permute(1, 2, 0).contiguous()

        outs = []
        c = color.float().clamp_min(0.0)
        for i in range(color.shape[0]):
            out = pyoidn.denoise(
                hwc(c, i),
                None if albedo is None else hwc(albedo, i),
                None if normal is None else hwc(normal, i),
                hdr=True,
                clean_aux=self.clean_aux,
                quality=self.quality,
            )
            outs.append(out.permute(2, 0, 1))
        return torch.stack(outs).to(color.dtype)


class ASVGF(SVGF):
    """SVGF with A-SVGF-style history rejection (:mod:`denoise.gradients`); other parameters the paper's."""

    name = "asvgf"

    def __init__(self, params: SVGFParams | None = None) -> None:
        super().__init__(SVGFParams(reject_gradients=True) if params is None else params)


class TemporalOIDN:
    """Temporal, then spatial: SVGF's accumulated colour denoised by OIDN with the frame's albedo and normal.

    SVGF's reprojected accumulation of the demodulated colour runs without its a-trous passes; its output is
    remodulated and handed to OIDN. The temporal half removes most of the variance and keeps frames consistent;
    OIDN removes the rest and the residual flicker of the history's restarts. Gradient rejection is on by default,
    so that OIDN sees the current shading where it changed.

    Args:
        alpha: smallest colour blend weight of the accumulation (SVGF's 0.2).
        reject_gradients: history rejection from temporal gradients.
        quality: OIDN's quality (``"high"``, ``"balanced"``, ``"fast"``).
    """

    name = "temporal_oidn"

    def __init__(self, alpha: float = 0.2, reject_gradients: bool = True, quality: str = "high") -> None:
        self.params = SVGFParams(alpha_color=alpha, iterations=0, feedback_iteration=0,
                                 reject_gradients=reject_gradients)  # fmt: skip
        self.oidn = OIDN(quality=quality)
        self.reset()

    def reset(self) -> None:
        """Start a new sequence."""
        self._state: SVGFState | None = None

    def __call__(self, frame: Frame) -> torch.Tensor:
        """Accumulate ``frame`` into the history, then denoise the accumulated colour with OIDN."""
        if self._state is not None and self._state.illumination.shape[-2:] != frame["color"].shape[-2:]:
            self._state = None
        accumulated, self._state = svgf(frame, self._state, self.params)
        return self.oidn({**frame, "color": accumulated})


METHODS: dict[str, Callable[..., Method]] = {
    "noisy": Noisy,
    "temporal": Temporal,
    "atrous": Atrous,
    "bilateral": Bilateral,
    "svgf": SVGF,
    "asvgf": ASVGF,
    "oidn": OIDN,
    "temporal_oidn": TemporalOIDN,
}


def make_method(name: str, **options: object) -> Method:
    """A new denoiser by registry name, with its constructor options.

    Raises:
        ValueError: ``name`` is not in :data:`METHODS` (the message lists the names).

    Example:
        >>> make_method("svgf").name
        'svgf'
        >>> make_method("nlm")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: unknown denoising method 'nlm'; available: noisy, temporal, atrous, bilateral, svgf, asvgf, ...
    """
    if name not in METHODS:
        raise ValueError(f"unknown denoising method {name!r}; available: {', '.join(METHODS)}")
    return METHODS[name](**options)


def run(method: Method | str, frames: Iterable[Frame]) -> Iterator[torch.Tensor]:
    """Denoise a sequence: reset ``method`` (or make it by name), then yield its output for each frame in order."""
    m = make_method(method) if isinstance(method, str) else method
    m.reset()
    for frame in frames:
        yield m(frame)
