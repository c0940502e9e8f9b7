"""RenderSettings: every argument that decides a render's samples, validated once, in one frozen record.

``render``, ``render_samples``/``merge_samples`` and the execution layer all start from a
:class:`RenderSettings`; its :meth:`~RenderSettings.key` is what a checkpoint stores so that a
resume refuses a different render. Integrator options are checked against the integrator's
declared options (:mod:`torchrt.integrators.base`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from torchrt.film.adaptive import AdaptiveOptions
from torchrt.film.fireflies import CLAMP_MODES
from torchrt.integrators import get_integrator, integrator_names
from torchrt.keys import describe
from torchrt.sampling.samplers import DEFAULT_SAMPLER, SAMPLER_TYPES

__all__ = ["OUTLIER_METHODS", "SAMPLERS", "RenderSettings"]

SAMPLERS = SAMPLER_TYPES
#: Outlier handling methods of ``render(outliers=...)``.
OUTLIER_METHODS = (None, "zirr", "decoro")
#: Arguments of a render that are not integrator options, with their defaults.
_RENDER_ARGUMENTS: dict[str, Any] = {
    "integrator": "path", "sampler": DEFAULT_SAMPLER, "seed": 0, "frame": 0, "adaptive": None, "clamp": None,
    "clamp_mode": "luminance", "clamp_indirect_only": False, "outliers": None, "batch_lanes": 1 << 18,
}  # fmt: skip


@dataclass(frozen=True)
class RenderSettings:
    """What decides a render's samples, checked when it is made.

    Attributes:
        spp: samples per pixel (>= 1); with budget-driven adaptive sampling, the average.
        integrator: a registered integrator (:func:`torchrt.integrators.integrator_names`).
        sampler: one of :data:`SAMPLERS`.
        seed: seed of the counter-based random numbers.
        frame: frame index (decorrelates animation frames).
        adaptive: ``None``, or :class:`~torchrt.film.adaptive.AdaptiveOptions` (a mode name is
            turned into one).
        clamp: clamp each sample's colour to this value (> 0), or None.
        clamp_mode: ``"luminance"`` or ``"channel"``.
        clamp_indirect_only: clamp only light that arrived after a bounce (integrators that
            split it off: ``path``, ``direct``).
        outliers: one of :data:`OUTLIER_METHODS`.
        options: integrator options (a copy of what was given; treat as read-only).
        batch_lanes: (sample, pixel) lanes shaded together; bounds memory, never the image.

    Raises:
        ValueError: an unknown integrator, sampler, option, clamp mode or outlier method (the
            message lists the allowed values), ``spp < 1``, or ``clamp <= 0``.

    Example:
        >>> RenderSettings(spp=4, integrator="ao", options={"ao_sampling": "uniform"}).stream
        0
        >>> RenderSettings(integrator="ao", options={"max_depth": 3})
        Traceback (most recent call last):
        ...
        ValueError: integrator 'ao' has no option 'max_depth'; its options: max_distance, ao_sampling
    """

    spp: int = 1
    integrator: str = "path"
    sampler: str = DEFAULT_SAMPLER
    seed: int = 0
    frame: int = 0
    adaptive: AdaptiveOptions | None = None
    clamp: float | None = None
    clamp_mode: str = "luminance"
    clamp_indirect_only: bool = False
    outliers: str | None = None
    options: Mapping[str, object] = field(default_factory=dict)
    batch_lanes: int = 1 << 18

    def __post_init__(self) -> None:
        integrator = get_integrator(self.integrator)  # raises for an unknown name
        unknown = sorted(set(self.options) - set(integrator.options))
        if unknown:
            allowed = ", ".join(integrator.options) or "none"
            raise ValueError(f"integrator {self.integrator!r} has no option {unknown[0]!r}; its options: {allowed}")
        if int(self.spp) < 1:
            raise ValueError(f"spp must be >= 1, got {self.spp}")
        if self.sampler not in SAMPLERS:
            raise ValueError(f"unknown sampler {self.sampler!r}; available: {', '.join(SAMPLERS)}")
        if self.clamp is not None and not self.clamp > 0:
            raise ValueError(f"clamp must be > 0, got {self.clamp}")
        if self.clamp_mode not in CLAMP_MODES:
            raise ValueError(f"unknown clamp_mode {self.clamp_mode!r}; available: {', '.join(CLAMP_MODES)}")
        if self.clamp_indirect_only and not integrator.splits_indirect:
            names = [n for n in integrator_names() if get_integrator(n).splits_indirect]
            raise ValueError(f"clamp_indirect_only needs the {' or '.join(names)} integrator")
        if isinstance(self.adaptive, str):
            object.__setattr__(self, "adaptive", AdaptiveOptions(mode=self.adaptive))
        if self.outliers not in OUTLIER_METHODS:
            allowed = ", ".join(map(str, OUTLIER_METHODS))
            raise ValueError(f"unknown outliers method {self.outliers!r}; available: {allowed}")
        if int(self.batch_lanes) < 1:
            raise ValueError(f"batch_lanes must be >= 1, got {self.batch_lanes}")
        object.__setattr__(self, "options", dict(self.options))  # a copy: the caller's dict may change

    @classmethod
    def from_kwargs(cls, spp: int = 1, **kwargs: Any) -> RenderSettings:
        """Settings from ``render``-style keywords: known render arguments, the rest integrator options."""
        args = {k: kwargs.pop(k, v) for k, v in _RENDER_ARGUMENTS.items()}
        return cls(spp=int(spp), options=kwargs, **args)

    @property
    def stream(self) -> int:
        """The sampler's seed stream: ``seed * 1000003 + frame``."""
        return self.seed * 1000003 + self.frame

    @property
    def tracks_indirect(self) -> bool:
        """Whether shading must split off the indirect light (indirect-only clamping)."""
        return self.clamp is not None and self.clamp_indirect_only

    def key(self, scene: Any, camera: Any) -> str:
        """The description of everything that decides the samples, for checkpoints.

        ``spp`` is part of it only for the samplers whose points depend on it (``stratified``,
        ``zsobol``): other renders may be resumed to more samples.
        """
        spp_key = self.spp if self.sampler in ("stratified", "zsobol") else "any"
        geometry = [len(scene.shape_names), scene.num_triangles, scene.num_spheres, str(scene.device), str(scene.dtype)]
        return describe(
            "render", getattr(scene, "source", None), geometry, [camera.width, camera.height],
            camera.world_from_camera, type(camera).__name__, getattr(camera, "fov", None), spp_key, self.integrator,
            self.sampler, self.seed, self.frame,
            self.adaptive, self.clamp, self.clamp_mode, self.clamp_indirect_only, self.outliers, dict(self.options),
        )  # fmt: skip
