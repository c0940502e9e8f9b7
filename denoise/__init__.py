"""Denoising of 1-spp renders with G-buffers: SVGF, its parts, baselines and metrics (torch + kornia only).

The package reads frames through the renderer's G-buffer channel contract (:mod:`torchrt.channels`: ``color``,
``albedo``, ``normal``, ``depth``, ``mesh_id``, ``emission``, ``motion``, ... as ``(B, C, H, W)`` tensors), so it works
on the output of any renderer. Of torchrt it imports only that contract module (frame validation, emission split,
albedo (de)modulation, luminance), and, in the evaluation script and the study hook, torchrt's public API. One concept
per module:

- :mod:`denoise.reprojection`: backward reprojection by motion vectors with per-tap consistency tests;
- :mod:`denoise.variance`: temporal accumulation of colour and luminance moments, the variance estimate;
- :mod:`denoise.gradients`: history rejection where the shading changed (after A-SVGF, Schied et al. 2018);
- :mod:`denoise.guides` and :mod:`denoise.filters`: edge-stopping weights, the a-trous wavelet filter and a
  variance-driven joint bilateral filter;
- :mod:`denoise.native`: the fused CPU kernels behind the tap sums, guides and reprojection (the tensor code
  stays the reference and the path for other devices);
- :mod:`denoise.svgf`: the SVGF pipeline as a pure function with explicit state (Schied et al. 2017);
- :mod:`denoise.baselines`: the methods of the study behind one interface, by name (:data:`METHODS`);
- :mod:`denoise.metrics`: relMSE, PSNR, SSIM, HDR-FLIP and temporal stability errors;
- :mod:`denoise.evaluate` and :mod:`denoise.report`: the evaluation script and its report files, which share
  :mod:`denoise.results` (the per-method results and their summary over seeds);
- :mod:`denoise.matrix`: the sampler x denoiser matrix (lesson L19).
"""

from denoise.baselines import (
    ASVGF,
    METHODS,
    OIDN,
    SVGF,
    Atrous,
    Bilateral,
    Method,
    Noisy,
    Temporal,
    TemporalOIDN,
    make_method,
    run,
)
from denoise.filters import (
    atrous,
    atrous_step,
    bilateral_guide,
    cross_bilateral,
    joint_bilateral,
    variance_bilateral,
    variance_sigma,
)
from denoise.gradients import gradient_alpha, history_rejection
from denoise.guides import Guides, make_guides
from denoise.metrics import flip, psnr, relmse, ssim, temporal_error, to_srgb
from denoise.reprojection import Reprojection, bilinear_taps, pixel_centers, reproject, warp
from denoise.svgf import SVGFParams, SVGFState, svgf
from denoise.variance import (
    accumulate,
    estimate_variance,
    luminance,
    luminance_moments,
    prefilter_variance,
    spatial_variance,
    temporal_variance,
)
from torchrt.channels import CHANNELS, Frame, check_frame, demodulate, demodulate_frame, remodulate, remodulate_frame

__all__ = [
    "ASVGF",
    "CHANNELS",
    "METHODS",
    "OIDN",
    "SVGF",
    "Atrous",
    "Bilateral",
    "Frame",
    "Guides",
    "Method",
    "Noisy",
    "Reprojection",
    "SVGFParams",
    "SVGFState",
    "Temporal",
    "TemporalOIDN",
    "accumulate",
    "atrous",
    "atrous_step",
    "bilateral_guide",
    "bilinear_taps",
    "check_frame",
    "cross_bilateral",
    "demodulate",
    "demodulate_frame",
    "estimate_variance",
    "flip",
    "gradient_alpha",
    "history_rejection",
    "joint_bilateral",
    "luminance",
    "luminance_moments",
    "make_guides",
    "make_method",
    "pixel_centers",
    "prefilter_variance",
    "psnr",
    "relmse",
    "remodulate",
    "remodulate_frame",
    "reproject",
    "run",
    "spatial_variance",
    "ssim",
    "svgf",
    "temporal_error",
    "temporal_variance",
    "to_srgb",
    "variance_bilateral",
    "variance_sigma",
    "warp",
]
