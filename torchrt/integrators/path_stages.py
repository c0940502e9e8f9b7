"""The stages of one bounce of the wavefront path tracer, each a pure function of its records.

A bounce (:func:`torchrt.integrators.path.shade_path` runs them in this order):

1. :func:`trace` - the closest hit of every live path's ray and the surface there;
2. :func:`emission` - the radiance the ray found (an emitter or the environment), weighted by
   multiple importance sampling against the light sample of the previous vertex;
3. :func:`surface_vertex` - the paths that go on from a surface (the compaction), their local frame,
   outgoing direction and material;
4. :func:`bounce_samples` - the bounce's sample values;
5. :func:`next_event` - next-event estimation: light samples, the BSDF at them, MIS weights and
   the shadow query;
6. :func:`scatter` - BSDF sampling, the throughput, Russian roulette, and the rays of the next bounce.

Estimator (Veach 1997, ch. 9; pbrt-v4 ``PathIntegrator::Li``)::

    L = sum over vertices of  beta * [ Le(hit) w_bsdf + f(wo, wl) Le(wl) w_light / p_light(wl) ]

with the power heuristic (both pdfs per unit solid angle, the light pdf including its selection
probability), ``w = 1`` for delta lobes and delta lights. These functions are the definition of the
algorithm: the native kernel (:mod:`torchrt.integrators.native_path`) computes the same per lane,
and the tests hold the two together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from torchrt.geometry.frame import orthonormal_basis
from torchrt.geometry.offset import spawn_rays, spawn_rays_to
from torchrt.integrators.path_state import BounceSamples, PathState, Vertex
from torchrt.lights.lightset import LightSet
from torchrt.materials.table import MaterialTable
from torchrt.sampling.samplers import BOUNCE_DIMENSIONS, CAMERA_DIMENSIONS, Sampler
from torchrt.scene.scene import Scene, SurfaceInteraction

__all__ = [
    "NextEvent",
    "bounce_samples",
    "emission",
    "gbuffer",
    "next_event",
    "power_heuristic",
    "scatter",
    "surface_vertex",
    "trace",
]


def power_heuristic(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Veach's power heuristic ``a^2 / (a^2 + b^2)`` of two densities (0 where both are 0, 1 where ``a^2`` is infinite).

    The last as pbrt-v4's ``PowerHeuristic``: an infinite density wins outright instead of giving inf/inf.
    """
    a2, b2 = a * a, b * b
    w = torch.where(a2 + b2 > 0, a2 / (a2 + b2).clamp(min=1e-300), torch.zeros_like(a))
    return torch.where(torch.isinf(a2), torch.ones_like(w), w)


def trace(scene: Scene, state: PathState, with_uv: bool) -> tuple[torch.Tensor, SurfaceInteraction]:
    """The closest hit of each path's ray: ``(primitive id (N,), surface interaction)``."""
    hits = scene.trace(state.origin, state.direction)
    return hits.prim_id, scene.interaction(state.origin, state.direction, hits, with_uv=with_uv)


def emission(
    lights: LightSet,
    state: PathState,
    prim_id: torch.Tensor,
    si: SurfaceInteraction,
    strategy: str,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Radiance the paths' rays found, weighted: ``(contribution (N,3), unweighted emitted radiance (N,3))``.

    The emitter hit (or the environment, for rays that escape), times ``beta``, times the MIS
    weight against the light sample of the previous vertex (1 after a delta lobe or from the
    camera). With ``strategy="light"`` emitters found by BSDF sampling after a non-delta bounce
    count nothing; with ``"bsdf"`` no light sample competes, so the weight is 1.
    """
    counted = state.prev_delta if strategy == "light" else torch.ones_like(state.prev_delta)
    d = state.direction
    le_hit, pdf_hit = lights.hit_emission(prim_id, si.p, si.n, d, state.prev_p, state.prev_n)
    if lights.has_environment:
        le_esc, pdf_esc = lights.escape_emission(d, state.prev_p, state.prev_n)
    else:
        le_esc, pdf_esc = torch.zeros_like(d), torch.zeros_like(state.prev_pdf)
    le = torch.where(si.valid[:, None], le_hit, le_esc)
    pdf_l = torch.where(si.valid, pdf_hit, pdf_esc)
    if strategy == "mis":
        w = torch.where(state.prev_delta, torch.ones_like(pdf_l), power_heuristic(state.prev_pdf, pdf_l))
    else:
        w = torch.ones_like(pdf_l)
    return state.beta * le * (w * counted.to(le.dtype))[:, None], le


def surface_vertex(
    state: PathState, si: SurfaceInteraction, materials: MaterialTable, keep: torch.Tensor, regular: bool
) -> tuple[PathState, Vertex]:
    """The paths at rows ``keep`` (those that hit a surface and may bounce again) and their vertices.

    The local frame is Duff et al.'s about the shading normal; ``wo`` points back along the ray.
    With ``regular``, lanes that have made a non-delta bounce use their material's regularized copy.
    """
    state = state.take(keep)
    ns = si.ns.index_select(0, keep)
    shape_id = si.shape_id.index_select(0, keep)
    mat = materials.material_of(shape_id)
    if regular:
        mat = materials.regularized_id(mat, state.rough_seen)
    s, t = orthonormal_basis(ns)
    back = -state.direction
    wo = torch.stack([(back * s).sum(1), (back * t).sum(1), (back * ns).sum(1)], 1)
    return state, Vertex(
        p=si.p.index_select(0, keep), ng=si.n.index_select(0, keep), ns=ns, s=s, t=t, wo=wo, material=mat,
        uv=si.uv.index_select(0, keep) if si.uv is not None else None, delta_only=materials.delta_only(mat),
    )  # fmt: skip


def bounce_samples(sampler: Sampler, state: PathState, depth: int, dtype: torch.dtype) -> BounceSamples:
    """The sample values of bounce ``depth`` for every path (dimensions from ``CAMERA + depth * BOUNCE``)."""
    dim = CAMERA_DIMENSIONS + depth * BOUNCE_DIMENSIONS
    return BounceSamples.from_pairs(sampler.get_pairs(state.pixel, state.index, dim, 4).to(dtype))


@dataclass(frozen=True)
class NextEvent:
    """What next-event estimation adds: ``contribution`` (M,3) to the paths' radiance at rows ``row`` (M,).

    With splitting a path gets several rows; unoccluded light samples only.
    """

    row: torch.Tensor
    contribution: torch.Tensor


def next_event(
    scene: Scene,
    lights: LightSet,
    materials: MaterialTable,
    state: PathState,
    vertex: Vertex,
    u: BounceSamples,
    with_bsdf_pdf: bool,
) -> NextEvent:
    """Light samples from every vertex, the BSDF at them, their MIS weights and their shadow rays.

    One light sample per vertex, or with ``lights.split_lights > 1`` one below each node of the light
    BVH's split cut. ``with_bsdf_pdf`` (strategy ``"mis"``) weights by the power heuristic against the
    BSDF's density of the same direction; otherwise (strategy ``"light"``) by 1.
    """
    if lights.split_lights > 1:
        ls, owner = lights.sample_li_split(vertex.p, vertex.ns, u.light_select, u.light)
        at, beta = vertex.take(owner), state.beta.index_select(0, owner)
    else:
        ls = lights.sample_li(vertex.p, vertex.ns, u.light_select, u.light)
        owner, at, beta = torch.arange(state.size, device=vertex.p.device), vertex, state.beta
    wl = at.to_local(ls.wi)
    f, pdf_b = materials.eval_pdf(at.material, at.wo, wl, with_pdf=with_bsdf_pdf, uv=at.uv)
    ok = ls.valid & ~at.delta_only & (f > 0).any(1)
    if pdf_b is None:
        pdf_b = torch.zeros_like(ls.pdf)
    w_l = torch.where(ls.delta, torch.ones_like(ls.pdf), power_heuristic(ls.pdf, pdf_b))
    contrib = beta * f * ls.radiance * (w_l / ls.pdf.clamp(min=1e-30))[:, None]
    test = ok.nonzero().flatten()
    if test.numel() == 0:
        return NextEvent(owner[:0], contrib[:0])
    pf, nf = at.p.index_select(0, test), at.ng.index_select(0, test)
    so, sd, t_max = spawn_rays_to(pf, nf, ls.point.index_select(0, test))
    so_inf, sd_inf = spawn_rays(pf, nf, ls.wi.index_select(0, test))
    fin = ls.finite.index_select(0, test)
    so = torch.where(fin[:, None], so, so_inf)
    sd = torch.where(fin[:, None], sd, sd_inf)
    t_max = torch.where(fin, t_max, torch.full_like(t_max, math.inf))
    visible = (~scene.occluded(so, sd, t_max)).to(contrib.dtype)[:, None]
    return NextEvent(owner.index_select(0, test), contrib.index_select(0, test) * visible)


def scatter(
    materials: MaterialTable,
    state: PathState,
    vertex: Vertex,
    u: BounceSamples,
    roulette: bool,
) -> PathState:
    """Sample the BSDF at every vertex and return the paths that go on, with their next rays.

    The throughput is multiplied by the sample's weight (``f cos / pdf``); paths whose sample failed
    or whose throughput is 0 end. With ``roulette``, a path survives with probability
    ``min(max throughput, 0.95)`` and its throughput is divided by it.
    """
    bs = materials.sample(vertex.material, vertex.wo, u.bsdf_lobe, u.bsdf, vertex.uv)
    beta = state.beta * bs.weight
    wi = vertex.to_world(bs.wi)
    live = bs.valid & (beta > 0).any(1)
    if roulette:
        q = beta.amax(1).clamp(max=0.95)
        survive = u.roulette < q
        beta = beta / q.clamp(min=1e-30)[:, None]
        live = live & survive
    keep = live.nonzero().flatten()
    moved = state.replace(beta=beta, rough_seen=state.rough_seen | ~bs.delta).take(keep)
    prev_p, ng, wi, prev_n = (x.index_select(0, keep) for x in (vertex.p, vertex.ng, wi, vertex.ns))
    origin, direction = spawn_rays(prev_p, ng, wi)
    return moved.replace(
        origin=origin, direction=direction, prev_p=prev_p, prev_n=prev_n, prev_pdf=bs.pdf.index_select(0, keep),
        prev_delta=bs.delta.index_select(0, keep),
    )  # fmt: skip


def gbuffer(
    si: SurfaceInteraction,
    direction: torch.Tensor,
    origin: torch.Tensor,
    forward: torch.Tensor,
    materials: MaterialTable,
    emission: torch.Tensor,
) -> dict[str, torch.Tensor]:
    """The first hit's G-buffer (N,C): albedo, normal (towards the camera), depth, position, mesh id, emission."""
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
