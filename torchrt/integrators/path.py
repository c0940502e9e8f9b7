"""The wavefront path tracer: next-event estimation, BSDF sampling and MIS, Russian roulette.

One call shades a batch of camera rays (lanes). Each bounce runs the stages of
:mod:`torchrt.integrators.path_stages` over a :class:`~torchrt.integrators.path_state.PathState`
of the live paths: the closest hit, the emission found there (MIS-weighted against light
sampling), the compaction to the paths that go on from surfaces, next-event estimation with its
shadow query, and BSDF sampling with Russian roulette.

Depth follows Mitsuba 3: ``max_depth = 1`` shows emitters seen directly, ``2`` adds direct
lighting, and so on (``-1``: unbounded, ended by Russian roulette). Russian roulette starts at
``rr_depth`` with survival probability ``min(max throughput, 0.95)``.

Next-event estimation takes one light sample per vertex, or, with ``split_lights > 1``, one
below every node of the light BVH's adaptive split cut at the vertex (Conty Estevez and Kulla
2018): each with its own shadow ray, and MIS weights whose light pdf is the light's probability
within its slot (:meth:`~torchrt.lights.lightset.LightSet.selection_pmf`), the same pmf a
BSDF-sampled hit on that light is weighted with.

Strategies (the study flips them): ``"mis"`` (both, weighted), ``"light"`` (light sampling
only; emitters found by BSDF sampling after a non-delta bounce are ignored), ``"bsdf"``
(BSDF sampling only; delta lights are then invisible).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch

from torchrt.integrators.base import ShadingContext
from torchrt.integrators.native_path import NativePath, resolve_shading, staged_parts, staged_sampler
from torchrt.integrators.path_stages import (
    bounce_samples,
    emission,
    gbuffer,
    next_event,
    power_heuristic,
    scatter,
    surface_vertex,
    trace,
)
from torchrt.integrators.path_state import PathState
from torchrt.lights.light_bvh import DEFAULT_SPLIT_THRESHOLD
from torchrt.lights.lightset import LightSet, check_split_options
from torchrt.materials.table import MaterialTable
from torchrt.sampling.samplers import Sampler
from torchrt.scene.defaults import DEFAULT_MAX_DEPTH
from torchrt.scene.scene import Scene

__all__ = [
    "DEFAULT_LIGHT_SAMPLER", "STRATEGIES", "PathIntegrator", "PathOptions", "PreparedPath", "power_heuristic",
    "shade_path",
]  # fmt: skip

STRATEGIES = ("mis", "light", "bsdf")


@dataclass(frozen=True)
class PathOptions:
    """Options of the path and direct integrators (each is a per-render switch).

    Attributes:
        max_depth: longest path in segments (Mitsuba 3 semantics; -1 unbounded).
        rr_depth: depth from which Russian roulette may end paths.
        strategy: one of :data:`STRATEGIES`.
        hide_emitters: camera rays that hit an emitter or escape see black (its G-buffer kept).
        hide_specular_emitters: also hide emitters (and the environment) seen through chains of
            delta bounces from the camera (their mirror images), which leaves caustics and lit
            surfaces as they are.
        regularize: 0, or the GGX roughness that delta lobes get after a non-delta bounce
            (path regularization, Kaplanyan and Dachsbacher 2013; the material table must hold
            the regularized copies, :meth:`~torchrt.materials.table.MaterialTable.with_regularized`).
        track_indirect: also return ``indirect``, the part of ``color`` that arrived after at
            least one bounce (for clamping indirect light only).
    """

    max_depth: int = DEFAULT_MAX_DEPTH
    rr_depth: int = 5
    strategy: str = "mis"
    hide_emitters: bool = False
    hide_specular_emitters: bool = False
    regularize: float = 0.0
    track_indirect: bool = False

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ValueError(f"unknown strategy {self.strategy!r}; available: {', '.join(STRATEGIES)}")
        if self.max_depth == 0 or self.max_depth < -1:
            raise ValueError(f"max_depth must be -1 (unbounded) or >= 1, got {self.max_depth}")
        if self.rr_depth < 1:
            raise ValueError(f"rr_depth must be >= 1, got {self.rr_depth}")


def shade_path(
    scene: Scene,
    lights: LightSet,
    materials: MaterialTable,
    origin: torch.Tensor,
    direction: torch.Tensor,
    forward: torch.Tensor,
    pixel: torch.Tensor,
    index: torch.Tensor,
    sampler: Sampler,
    options: PathOptions,
) -> dict[str, torch.Tensor]:
    """Radiance of camera rays and their first-hit G-buffer: per-lane channels (N,C).

    Args:
        scene: the scene.
        lights: its :class:`~torchrt.lights.lightset.LightSet`.
        materials: its :class:`~torchrt.materials.table.MaterialTable`.
        origin: (N,3) camera ray origins, the scene's dtype.
        direction: (N,3) unit camera ray directions.
        forward: (3,) camera forward axis (for view-space depth).
        pixel: (N,) pixel index of each lane (a sampler coordinate).
        index: (N,) sample index of each lane.
        sampler: the render's sampler.
        options: :class:`PathOptions`.

    Returns:
        ``color, albedo, normal, depth, position, mesh_id, emission`` (the radiance the first hit
        emits towards the camera, or the environment seen directly), and ``indirect`` with
        ``options.track_indirect``.
    """
    num, dt = origin.shape[0], origin.dtype
    radiance = torch.zeros(num, 3, dtype=dt, device=origin.device)
    indirect = torch.zeros_like(radiance)
    regular = options.regularize > 0 and materials.num_regularized > 0
    use_light = options.strategy in ("mis", "light") and lights.count > 0
    state = PathState.camera(origin, direction, pixel, index)
    gbuf: dict[str, torch.Tensor] = {}
    depth = 0
    while state.size:
        prim_id, si = trace(scene, state, materials.has_textures)
        contrib, le = emission(lights, state, prim_id, si, options.strategy)
        if depth == 0:
            # the emission channel is what the colour holds of the first hit's emission: nothing when hidden
            gbuf = gbuffer(si, state.direction, origin, forward, materials,
                           torch.zeros_like(le) if options.hide_emitters else le)  # fmt: skip
            if options.hide_emitters:
                contrib = torch.zeros_like(contrib)
            radiance += contrib  # every lane, in order
        else:
            if options.hide_specular_emitters:
                contrib = torch.where(state.rough_seen[:, None], contrib, torch.zeros_like(contrib))
            radiance.index_add_(0, state.lane, contrib)
        if depth >= 2:
            indirect.index_add_(0, state.lane, contrib)
        alive = si.valid & ((options.max_depth < 0) | (depth + 1 < options.max_depth))
        keep = alive.nonzero().flatten()
        if keep.numel() == 0:
            break
        state, vertex = surface_vertex(state, si, materials, keep, regular)
        u = bounce_samples(sampler, state, depth, dt)
        if use_light:
            nee = next_event(scene, lights, materials, state, vertex, u, options.strategy == "mis")
            lanes = state.lane.index_select(0, nee.row)
            radiance.index_add_(0, lanes, nee.contribution)
            if depth >= 1:
                indirect.index_add_(0, lanes, nee.contribution)
        state = scatter(materials, state, vertex, u, depth + 1 >= options.rr_depth)
        depth += 1
    out = {"color": radiance, **gbuf}  # as summed: non-finite samples are counted and dropped by the shader
    if options.track_indirect:
        out["indirect"] = indirect
    return out


#: Default light selection of the path tracers.
DEFAULT_LIGHT_SAMPLER = "power"


class PathIntegrator:
    """The ``path`` integrator (and ``direct``: the same estimator at ``max_depth = 2``, as Mitsuba's).

    Options (``render(**options)``): ``max_depth`` (default: the scene file's, else 8; -1
    unbounded; not for ``direct``), ``rr_depth`` (5; not for ``direct``), ``strategy``
    (:data:`STRATEGIES`), ``hide_emitters`` (False, True or ``"specular"``), ``light_sampler``
    (``"uniform"`` | ``"power"`` | ``"bvh"``), ``sphere_sampling`` (``"cone"`` | ``"area"``),
    ``regularize`` (0, or the GGX roughness given to delta lobes after a non-delta bounce,
    shrinking as ``regularize * spp^(-1/4)``; lesson L16), ``split_lights`` (1; up to this many
    light samples and shadow rays per vertex, one below each node of the light BVH's adaptive
    split cut, needs ``light_sampler="bvh"``; Conty Estevez and Kulla 2018),
    ``split_threshold`` (0.9, the splitting error above which a node is split) and ``shading``
    (``"auto"``: the fused native kernel where it runs, float32 scenes on the native CPU accelerator,
    else the tensor stages; ``"fused"``, ``"staged"`` (the tensor loop with native stage kernels) or
    ``"tensor"``; :mod:`torchrt.integrators.native_path`; ``TORCHRT_NATIVE=0`` makes ``auto`` the
    tensor stages). Every way computes the same estimator; :attr:`PreparedPath.shading` says which one runs.
    """

    splits_indirect = True

    def __init__(self, name: str = "path") -> None:
        self.name = name
        self.direct = name == "direct"
        options: dict[str, object] = {
            "max_depth": None, "rr_depth": 5, "strategy": "mis", "hide_emitters": False,
            "light_sampler": DEFAULT_LIGHT_SAMPLER, "sphere_sampling": "cone", "regularize": 0.0,
            "split_lights": 1, "split_threshold": DEFAULT_SPLIT_THRESHOLD, "shading": "auto",
        }  # fmt: skip
        if self.direct:
            del options["max_depth"], options["rr_depth"]
        self.options = options

    def prepare(
        self, scene: Scene, options: Mapping[str, object], spp: int, track_indirect: bool
    ) -> PreparedPath:
        """Everything a render shades with: light set, material table, :class:`PathOptions` and the shading.

        The light set and material table are made once per scene version; the native records of
        the fused kernel once per render.

        Raises:
            ValueError: an unknown light sampler, sphere sampling, strategy or shading, a ``regularize``
                outside [0, 1], a bad ``hide_emitters`` or ``max_depth``, splitting options out of
                range or splitting without the light BVH, or a native shading that cannot run here.
        """
        defaults = getattr(scene, "render_options", {}) or {}
        light_sampler = str(options.get("light_sampler", DEFAULT_LIGHT_SAMPLER))
        sphere_sampling = str(options.get("sphere_sampling", "cone"))
        split_lights = options.get("split_lights", 1)
        split_threshold = options.get("split_threshold", DEFAULT_SPLIT_THRESHOLD)
        check_split_options(light_sampler, split_lights, split_threshold)  # type: ignore[arg-type]
        lights, table = scene.cached(
            ("path", light_sampler, sphere_sampling),
            lambda: (
                LightSet(scene, light_sampler=light_sampler, sphere_sampling=sphere_sampling),
                MaterialTable(scene.materials, device=scene.device, emitters=scene.shape_emitters),
            ),
        )
        if split_lights != 1:
            lights = lights.with_split(split_lights, split_threshold)  # type: ignore[arg-type]
        regularize = float(options.get("regularize", 0.0))  # type: ignore[arg-type]
        if not 0.0 <= regularize <= 1.0:
            raise ValueError(f"regularize must be in [0, 1] (a GGX roughness), got {regularize}")
        if regularize > 0:
            table = table.with_regularized(regularize * spp**-0.25)
        if self.direct:
            max_depth, rr_depth = 2, 1 << 30
        else:
            max_depth = int(options.get("max_depth", defaults.get("max_depth", DEFAULT_MAX_DEPTH)))  # type: ignore[arg-type]
            rr_depth = int(options.get("rr_depth", defaults.get("rr_depth", 5)))  # type: ignore[arg-type]
        hide = options.get("hide_emitters", defaults.get("hide_emitters", False))
        if hide not in (False, True, "specular"):
            raise ValueError(f"hide_emitters must be False, True or 'specular', got {hide!r}")
        popts = PathOptions(
            max_depth=max_depth,
            rr_depth=rr_depth,
            strategy=str(options.get("strategy", "mis")),
            hide_emitters=bool(hide),
            hide_specular_emitters=hide == "specular",
            regularize=regularize * spp**-0.25,
            track_indirect=track_indirect,
        )
        shading = resolve_shading(str(options.get("shading", "auto")), scene)
        native = NativePath(scene, lights, table) if shading == "fused" else None
        if shading == "staged":
            lights, table = staged_parts(lights, table)
        return PreparedPath(lights, table, popts, shading, native)

    def shade(
        self, ctx: ShadingContext, origins: torch.Tensor, directions: torch.Tensor, pixel: torch.Tensor,
        index: torch.Tensor,
    ) -> dict[str, torch.Tensor]:  # fmt: skip
        """:func:`shade_path` with the prepared light set, material table and options, as prepared to run."""
        prep: PreparedPath = ctx.state
        if prep.native is not None:
            return prep.native.shade(origins, directions, ctx.forward, pixel, index, ctx.sampler, prep.options)
        sampler = staged_sampler(ctx.sampler) if prep.shading == "staged" else ctx.sampler
        return shade_path(ctx.scene, prep.lights, prep.materials, origins, directions, ctx.forward, pixel, index,
                          sampler, prep.options)  # fmt: skip


@dataclass(frozen=True)
class PreparedPath:
    """What :meth:`PathIntegrator.prepare` makes once per render.

    Attributes:
        lights: the light set (its stages native for ``staged``).
        materials: the material table (likewise).
        options: the :class:`PathOptions`.
        shading: ``"fused"``, ``"staged"`` or ``"tensor"``: which way the paths are shaded.
        native: the fused kernel's records (``fused`` only).
    """

    lights: Any
    materials: Any
    options: PathOptions
    shading: str
    native: NativePath | None = None

