"""The wavefront path tracer: next-event estimation, BSDF sampling and MIS, Russian roulette.

One call shades a batch of camera rays (lanes). Each bounce runs, for the live lanes only:
one closest-hit query, emission of what was hit (MIS-weighted against light sampling), one
light sample with its shadow (occlusion) query, one BSDF sample, Russian roulette, and
compaction. Estimator (Veach 1997, ch. 9; pbrt-v4 ``PathIntegrator::Li``)::

    L = sum over vertices of  beta * [ Le(hit) w_bsdf + f(wo, wl) Le(wl) w_light / p_light(wl) ]

with the power heuristic ``w_a = p_a^2 / (p_a^2 + p_b^2)`` (both pdfs per unit solid angle,
the light pdf including its selection probability), ``w = 1`` for delta lobes and delta lights.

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

Sample dimensions per bounce (``BOUNCE_DIMENSIONS = 8``, starting after the camera's):
``0`` light selection, ``1`` BSDF lobe, ``2-3`` point on the light, ``4-5`` BSDF direction,
``6`` Russian roulette.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import torch

from torchrt.geometry.frame import orthonormal_basis
from torchrt.geometry.offset import spawn_rays, spawn_rays_to
from torchrt.integrators.base import ShadingContext
from torchrt.lights.light_bvh import DEFAULT_SPLIT_THRESHOLD
from torchrt.lights.lightset import LightSet, check_split_options
from torchrt.materials.table import MaterialTable
from torchrt.sampling.samplers import BOUNCE_DIMENSIONS, CAMERA_DIMENSIONS, Sampler
from torchrt.scene.scene import Scene, SurfaceInteraction

__all__ = ["DEFAULT_LIGHT_SAMPLER", "STRATEGIES", "PathIntegrator", "PathOptions", "shade_path"]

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

    max_depth: int = 8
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


@dataclass(frozen=True)
class _Vertex:
    """What next-event estimation reads of a path vertex, one row per light sample."""

    p: torch.Tensor
    ng: torch.Tensor
    s: torch.Tensor
    t: torch.Tensor
    ns: torch.Tensor
    wo: torch.Tensor
    beta: torch.Tensor
    mat: torch.Tensor
    lane: torch.Tensor
    smooth: torch.Tensor
    uv: torch.Tensor | None


def _power_heuristic(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    a2, b2 = a * a, b * b
    return torch.where(a2 + b2 > 0, a2 / (a2 + b2).clamp(min=1e-300), torch.zeros_like(a))


def _take(index: torch.Tensor, *tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Rows ``index`` of each tensor (``index_select``, several times faster than ``t[index]`` here)."""
    return tuple(t.index_select(0, index) for t in tensors)


def _frame(ns: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    s, t = orthonormal_basis(ns)
    return s, t


def _to_local(v: torch.Tensor, s: torch.Tensor, t: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
    return torch.stack([(v * s).sum(1), (v * t).sum(1), (v * n).sum(1)], 1)


def _to_world(v: torch.Tensor, s: torch.Tensor, t: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
    return v[:, :1] * s + v[:, 1:2] * t + v[:, 2:] * n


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
        emits towards the camera, or the environment seen directly).
    """
    num = origin.shape[0]
    dt, dev = origin.dtype, origin.device
    radiance = torch.zeros(num, 3, dtype=dt, device=dev)
    indirect = torch.zeros(num, 3, dtype=dt, device=dev)
    rough_seen = torch.zeros(num, dtype=torch.bool, device=dev)  # a non-delta bounce happened (regularization)
    regular = options.regularize > 0 and materials.num_regularized > 0
    lane = torch.arange(num, device=dev)
    beta = torch.ones(num, 3, dtype=dt, device=dev)
    prev_p, prev_n = origin, torch.zeros_like(origin)
    prev_pdf = torch.zeros(num, dtype=dt, device=dev)
    prev_delta = torch.ones(num, dtype=torch.bool, device=dev)  # camera rays: no MIS
    o, d = origin, direction
    pix, idx = pixel, index
    use_light = options.strategy in ("mis", "light")
    use_bsdf_hits = options.strategy in ("mis", "bsdf")
    gbuf: dict[str, torch.Tensor] = {}
    textured = materials.has_textures
    depth = 0
    while lane.numel():
        hits = scene.trace(o, d)
        si = scene.interaction(o, d, hits, with_uv=textured)
        # ---- emission along the ray (MIS against the light sample of the previous vertex)
        if options.strategy == "light":
            counted = prev_delta
        else:
            counted = torch.ones_like(prev_delta)
        le_hit, pdf_hit = lights.hit_emission(hits.prim_id, si.p, si.n, d, prev_p, prev_n)
        le_esc, pdf_esc = (
            lights.escape_emission(d, prev_p, prev_n)
            if lights.has_environment
            else (torch.zeros_like(d), torch.zeros_like(prev_pdf))
        )
        le = torch.where(si.valid[:, None], le_hit, le_esc)
        pdf_l = torch.where(si.valid, pdf_hit, pdf_esc)
        if use_light and use_bsdf_hits:
            w = torch.where(prev_delta, torch.ones_like(pdf_l), _power_heuristic(prev_pdf, pdf_l))
        else:
            w = torch.ones_like(pdf_l)
        contrib = beta * le * (w * counted.to(dt))[:, None]
        if depth == 0:
            # the emission channel is what the colour holds of the first hit's emission: nothing when hidden
            gbuf = _gbuffer(si, d, origin, forward, materials, torch.zeros_like(le) if options.hide_emitters else le)
            if options.hide_emitters:
                contrib = torch.zeros_like(contrib)
        elif options.hide_specular_emitters:
            contrib = torch.where(rough_seen[:, None], contrib, torch.zeros_like(contrib))
        if depth == 0:  # every lane, in order
            radiance += contrib
        else:
            radiance.index_add_(0, lane, contrib)
        if depth >= 2:
            indirect.index_add_(0, lane, contrib)
        # ---- continue only from surfaces, within the depth budget
        alive = si.valid & ((options.max_depth < 0) | (depth + 1 < options.max_depth))
        keep = alive.nonzero().flatten()
        if keep.numel() == 0:
            break
        lane, beta, pix, idx, d, rough_seen = _take(keep, lane, beta, pix, idx, d, rough_seen)
        p, ng, ns, shape_id = _take(keep, si.p, si.n, si.ns, si.shape_id)
        uv = si.uv.index_select(0, keep) if si.uv is not None else None
        mat = materials.material_of(shape_id)
        if regular:
            mat = materials.regularized_id(mat, rough_seen)
        s, t = _frame(ns)
        wo = _to_local(-d, s, t, ns)
        dim = CAMERA_DIMENSIONS + depth * BOUNCE_DIMENSIONS
        u = sampler.get_pairs(pix, idx, dim, 4).to(dt)
        u_sel_lobe, u_light, u_bsdf, u_rr = u[:, 0:2], u[:, 2:4], u[:, 4:6], u[:, 6]
        # ---- next-event estimation
        if use_light and lights.count:
            smooth = materials.delta_only(mat)
            if lights.split_lights > 1:
                # several light samples per vertex (the light BVH's split cut); rows of the vertex by owner
                ls, owner = lights.sample_li_split(p, ns, u_sel_lobe[:, 0], u_light)
                at = _Vertex(*_take(owner, p, ng, s, t, ns, wo, beta, mat, lane, smooth),
                             uv.index_select(0, owner) if uv is not None else None)  # fmt: skip
            else:
                ls = lights.sample_li(p, ns, u_sel_lobe[:, 0], u_light)
                at = _Vertex(p, ng, s, t, ns, wo, beta, mat, lane, smooth, uv)
            wl = _to_local(ls.wi, at.s, at.t, at.ns)
            f, pdf_b = materials.eval_pdf(at.mat, at.wo, wl, with_pdf=use_bsdf_hits, uv=at.uv)
            ok = ls.valid & ~at.smooth & (f > 0).any(1)
            if pdf_b is None:
                pdf_b = torch.zeros_like(ls.pdf)
            w_l = torch.where(ls.delta, torch.ones_like(ls.pdf), _power_heuristic(ls.pdf, pdf_b))
            nee = at.beta * f * ls.radiance * (w_l / ls.pdf.clamp(min=1e-30))[:, None]
            test = ok.nonzero().flatten()
            if test.numel():
                pf, nf = at.p.index_select(0, test), at.ng.index_select(0, test)
                so, sd, t_max = spawn_rays_to(pf, nf, ls.point.index_select(0, test))
                so_inf, sd_inf = spawn_rays(pf, nf, ls.wi.index_select(0, test))
                fin = ls.finite.index_select(0, test)
                so = torch.where(fin[:, None], so, so_inf)
                sd = torch.where(fin[:, None], sd, sd_inf)
                t_max = torch.where(fin, t_max, torch.full_like(t_max, math.inf))
                blocked = scene.occluded(so, sd, t_max)
                vis = (~blocked).to(dt)[:, None]
                nee_vis = torch.nan_to_num(nee.index_select(0, test) * vis, nan=0.0, posinf=0.0)
                radiance.index_add_(0, at.lane.index_select(0, test), nee_vis)
                if depth >= 1:
                    indirect.index_add_(0, at.lane.index_select(0, test), nee_vis)
        # ---- BSDF sampling
        bs = materials.sample(mat, wo, u_sel_lobe[:, 1], u_bsdf, uv)
        beta = beta * bs.weight
        wi = _to_world(bs.wi, s, t, ns)
        live = bs.valid & (beta > 0).any(1)
        if depth + 1 >= options.rr_depth:
            q = beta.amax(1).clamp(max=0.95)
            survive = u_rr < q
            beta = beta / q.clamp(min=1e-30)[:, None]
            live = live & survive
        rough_seen = rough_seen | ~bs.delta
        keep = live.nonzero().flatten()
        lane, beta, pix, idx, rough_seen = _take(keep, lane, beta, pix, idx, rough_seen)
        prev_p, ng, wi, prev_n, prev_pdf, prev_delta = _take(keep, p, ng, wi, ns, bs.pdf, bs.delta)
        o, d = spawn_rays(prev_p, ng, wi)
        depth += 1
    radiance = torch.nan_to_num(radiance, nan=0.0, posinf=0.0, neginf=0.0)
    out = {"color": radiance, **gbuf}
    if options.track_indirect:
        out["indirect"] = torch.nan_to_num(indirect, nan=0.0, posinf=0.0, neginf=0.0)
    return out


def _gbuffer(
    si: SurfaceInteraction,
    direction: torch.Tensor,
    origin: torch.Tensor,
    forward: torch.Tensor,
    materials: MaterialTable,
    emission: torch.Tensor,
) -> dict[str, torch.Tensor]:
    valid = si.valid[:, None]
    n = torch.where(((si.ns * direction).sum(1, keepdim=True) > 0), -si.ns, si.ns)
    depth = ((si.p - origin) * forward).sum(1, keepdim=True)
    mat = materials.material_of(si.shape_id)
    return {
        "albedo": materials.albedo(mat, si.uv).to(origin.dtype),
        "normal": torch.where(valid, n, torch.zeros_like(n)),
        "depth": torch.where(valid, depth, torch.full_like(depth, math.inf)),
        "position": si.p,
        "mesh_id": si.shape_id[:, None].to(origin.dtype),
        "emission": torch.nan_to_num(emission, nan=0.0, posinf=0.0),
    }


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
    split cut, needs ``light_sampler="bvh"``; Conty Estevez and Kulla 2018) and
    ``split_threshold`` (0.9, the splitting error above which a node is split).
    """

    splits_indirect = True

    def __init__(self, name: str = "path") -> None:
        self.name = name
        self.direct = name == "direct"
        options: dict[str, object] = {
            "max_depth": None, "rr_depth": 5, "strategy": "mis", "hide_emitters": False,
            "light_sampler": DEFAULT_LIGHT_SAMPLER, "sphere_sampling": "cone", "regularize": 0.0,
            "split_lights": 1, "split_threshold": DEFAULT_SPLIT_THRESHOLD,
        }  # fmt: skip
        if self.direct:
            del options["max_depth"], options["rr_depth"]
        self.options = options

    def prepare(
        self, scene: Scene, options: Mapping[str, object], spp: int, track_indirect: bool
    ) -> tuple[LightSet, MaterialTable, PathOptions]:
        """The scene's light set and material table (made once per scene version) and the :class:`PathOptions`.

        Raises:
            ValueError: an unknown light sampler, sphere sampling or strategy, a ``regularize``
                outside [0, 1], a bad ``hide_emitters`` or ``max_depth``, splitting options out of
                range or splitting without the light BVH.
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
            max_depth = int(options.get("max_depth", defaults.get("max_depth", 8)))  # type: ignore[arg-type]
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
        return lights, table, popts

    def shade(
        self, ctx: ShadingContext, origins: torch.Tensor, directions: torch.Tensor, pixel: torch.Tensor,
        index: torch.Tensor,
    ) -> dict[str, torch.Tensor]:  # fmt: skip
        """:func:`shade_path` with the prepared light set, material table and options."""
        lights, table, popts = ctx.state
        return shade_path(ctx.scene, lights, table, origins, directions, ctx.forward, pixel, index, ctx.sampler, popts)

