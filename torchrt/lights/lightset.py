"""The scene's lights as one indexed set: sample a light from a shading point, or score a hit on one.

Light indices run over emissive triangles (each triangle of an emissive mesh is its own light,
as in pbrt-v4), then emissive spheres, point lights and infinite lights (a constant
environment or an environment map). The set answers the three questions of next-event
estimation with multiple importance sampling:

* :meth:`LightSet.sample_li` - choose a light with the light sampler (uniform, power, or the
  light BVH, which also uses the shading point) and a point or direction on it. The returned
  ``pdf`` is per unit solid angle at the shading point and **includes the selection
  probability**; delta lights (points) return the selection probability alone and ``delta``.
* :meth:`LightSet.hit_emission` - radiance of an area light that a BSDF-sampled ray hit, with
  the solid-angle pdf with which :meth:`sample_li` would have produced that direction.
* :meth:`LightSet.escape_emission` - the same for rays that leave the scene.

Area lights are one-sided: they emit on the side of their geometric normal (Mitsuba 3's
``area`` emitter; spheres emit outwards). Sphere lights are sampled by the cone they subtend
(``sphere_sampling="cone"``, the default; lesson L3) or uniformly by area (``"area"``).

References:
    pbrt-v4 ``LightSampler``, ``DiffuseAreaLight`` and ``PathIntegrator`` (``src/pbrt/lights.h``,
    ``src/pbrt/cpu/integrators.cpp``); E. Veach, PhD thesis, 1997, ch. 9 (MIS).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from torchrt.channels import luminance
from torchrt.lights.light_bvh import DEFAULT_SPLIT_THRESHOLD
from torchrt.lights.sampling import sphere_area_sample, sphere_cone_sample, triangle_area_sample
from torchrt.lights.selection import LIGHT_SAMPLERS, make_light_sampler

__all__ = ["MAX_SPLIT_LIGHTS", "SPHERE_SAMPLING", "LightSet", "LightSetSample", "check_split_options", "luminance",
           "spot_falloff"]  # fmt: skip

SPHERE_SAMPLING = ("cone", "area")

_TRI, _SPH, _POINT, _INF, _DIR = 0, 1, 2, 3, 4
_KINDS = 5
#: Most lights per shading point that splitting may take (shadow rays per vertex).
MAX_SPLIT_LIGHTS = 64
# Offsets of the 2D point-on-light uniforms of the split slots after the first: multiples of the
# R2 sequence's generator (Roberts 2018), so that each slot's pair stays uniform.
_R2 = (0.7548776662466927, 0.5698402909980532)


def check_split_options(light_sampler: str, split_lights: int, split_threshold: float) -> None:
    """Raise ``ValueError`` for splitting options out of range, or splitting without the light BVH."""
    if isinstance(split_lights, bool) or not isinstance(split_lights, int) or not 1 <= split_lights <= MAX_SPLIT_LIGHTS:
        raise ValueError(f"split_lights must be an integer in 1..{MAX_SPLIT_LIGHTS}, got {split_lights!r}")
    if not 0.0 <= float(split_threshold) <= 1.0:
        raise ValueError(f"split_threshold must be in [0, 1], got {split_threshold!r}")
    if split_lights > 1 and light_sampler != "bvh":
        raise ValueError(f"split_lights={split_lights} needs light_sampler='bvh' (splitting walks the light BVH), "
                         f"got light_sampler={light_sampler!r}")  # fmt: skip


@dataclass(frozen=True)
class LightSetSample:
    """One light sample per lane.

    Attributes:
        wi: (N,3) unit direction from the shading point to the light.
        radiance: (N,3) radiance arriving along ``wi`` if unoccluded (for a point light: ``I / d^2``).
        pdf: (N,) solid-angle density including the selection pmf (delta lights: the pmf alone).
        delta: (N,) bool, the sample came from a delta light (no MIS with BSDF sampling).
        point: (N,3) the sampled point (for infinite lights: unused, ``finite`` is False).
        normal: (N,3) the light's normal at ``point`` (zeros for points and infinite lights).
        finite: (N,) bool, the light is at a finite distance (shadow ray to ``point``).
        valid: (N,) bool; invalid lanes have zero radiance and pdf.
    """

    wi: torch.Tensor
    radiance: torch.Tensor
    pdf: torch.Tensor
    delta: torch.Tensor
    point: torch.Tensor
    normal: torch.Tensor
    finite: torch.Tensor
    valid: torch.Tensor


def spot_falloff(cos_theta: torch.Tensor, cutoff: torch.Tensor, beam: torch.Tensor) -> torch.Tensor:
    """Mitsuba 3's spot profile: 1 within ``beam`` (radians) of the axis, 0 from ``cutoff`` on, linear in angle between.

    ``cos_theta`` is the cosine between the spot's axis and the direction to the shading point.
    Point lights pass ``cutoff = beam = pi`` (1 everywhere).
    """
    angle = torch.acos(cos_theta.clamp(-1.0, 1.0))
    ramp = (cutoff - angle) / (cutoff - beam).clamp(min=1e-12)
    inside = torch.where(cos_theta >= torch.cos(beam), torch.ones_like(ramp), ramp.clamp(0.0, 1.0))
    return torch.where((cos_theta > torch.cos(cutoff)) | (cutoff >= math.pi), inside, torch.zeros_like(inside))


def _stack(rows: list[torch.Tensor], kw: dict[str, Any]) -> torch.Tensor:
    return torch.stack([r.to(**kw) for r in rows]) if rows else torch.zeros((0, 3), **kw)


def _environment(spec: Any, device: torch.device, dtype: torch.dtype) -> Any:
    from torchrt.lights import envmap

    if spec.type == "constant":
        return envmap.ConstantEnvironment(spec.params["radiance"].to(device=device, dtype=dtype))
    return envmap.EnvironmentMap.from_spec(spec, Path(spec.params["filename"]).parent, device=device, dtype=dtype)


class LightSet:
    """All emitters of a scene.

    Args:
        scene: a built :class:`~torchrt.scene.Scene` (``shape_emitters`` and ``emitters`` are read).
        light_sampler: ``"uniform"``, ``"power"`` or ``"bvh"`` (:data:`~torchrt.lights.selection.LIGHT_SAMPLERS`).
        sphere_sampling: ``"cone"`` or ``"area"``.
        split_lights: lights per shading point for :meth:`sample_li_split`, by the light BVH's
            adaptive tree splitting (1: one light, :meth:`sample_li`; more needs ``"bvh"``).
        split_threshold: the splitting error above which a node of the light BVH is split
            (0 to 1; :func:`~torchrt.lights.light_bvh.split.sample_split`).

    Raises:
        ValueError: an unknown light sampler or sphere sampling strategy, or splitting options
            out of range or without the light BVH.
    """

    def __init__(
        self,
        scene: Any,
        light_sampler: str = "power",
        sphere_sampling: str = "cone",
        split_lights: int = 1,
        split_threshold: float = DEFAULT_SPLIT_THRESHOLD,
    ) -> None:
        if light_sampler not in LIGHT_SAMPLERS:
            raise ValueError(f"unknown light_sampler {light_sampler!r}; available: {', '.join(LIGHT_SAMPLERS)}")
        if sphere_sampling not in SPHERE_SAMPLING:
            raise ValueError(f"unknown sphere_sampling {sphere_sampling!r}; available: {', '.join(SPHERE_SAMPLING)}")
        check_split_options(light_sampler, split_lights, split_threshold)
        self.split_lights, self.split_threshold = int(split_lights), float(split_threshold)
        prims = scene.primitives()
        self.sphere_sampling = sphere_sampling
        self.device, dtype = scene.device, scene.dtype
        kw = {"device": self.device, "dtype": dtype}
        num_tri = prims.num_triangles
        prim_shape = prims.prim_shape
        emit = [e for e in scene.shape_emitters]
        radiance_of_shape = torch.stack(
            [e.params["radiance"].to(**kw) if e is not None else torch.zeros(3, **kw) for e in emit]
        ) if emit else torch.zeros((0, 3), **kw)  # fmt: skip
        emissive_shape = torch.tensor([e is not None for e in emit], dtype=torch.bool, device=self.device)
        prim_emissive = emissive_shape[prim_shape] if prim_shape.numel() else torch.zeros(0, dtype=torch.bool)
        tri_ids = prim_emissive[:num_tri].nonzero().flatten()
        sph_prims = prim_emissive[num_tri:].nonzero().flatten()
        self.tri = prims.triangles[tri_ids]  # (T,3,3)
        self.tri_radiance = radiance_of_shape[prim_shape[tri_ids]]
        self.sph_center = prims.sphere_center[sph_prims]
        self.sph_radius = prims.sphere_radius[sph_prims]
        self.sph_radiance = radiance_of_shape[prim_shape[num_tri + sph_prims]]
        points = [e for e in scene.emitters if e.type in ("point", "spot")]
        self.pt_position = _stack([e.params["position"] for e in points], kw)
        self.pt_intensity = _stack([e.params["intensity"] for e in points], kw)
        # Spot lights are points with a falloff (Mitsuba 3's ``spot``); a point light's cone is the sphere.
        self.pt_axis = _stack([e.params.get("direction", torch.tensor([0.0, 0.0, 1.0])) for e in points], kw)
        cutoff = [math.radians(e.params.get("cutoff_angle", 180.0)) for e in points]
        beam = [math.radians(e.params.get("beam_width", 180.0)) for e in points]
        self.pt_cutoff = torch.tensor(cutoff, **kw)
        self.pt_beam = torch.tensor(beam, **kw)
        infinite = [e for e in scene.emitters if e.type in ("constant", "envmap")]
        self.environments = [_environment(e, self.device, dtype) for e in infinite]
        directional = [e for e in scene.emitters if e.type == "directional"]
        self.dir_direction = _stack([e.params["direction"] for e in directional], kw)
        self.dir_irradiance = _stack([e.params["irradiance"] for e in directional], kw)
        counts = [len(tri_ids), len(sph_prims), len(points), len(self.environments), len(directional)]
        self.offsets = [sum(counts[:k]) for k in range(len(counts))]
        self.count = sum(counts)
        self.kind = torch.cat([torch.full((c,), k, dtype=torch.int64) for k, c in enumerate(counts)]).to(self.device)
        self.local = torch.cat([torch.arange(c) for c in counts]).to(self.device)
        # Scene primitive -> light index (or -1), for scoring BSDF-sampled hits.
        self.light_of_prim = torch.full((prim_shape.numel(),), -1, dtype=torch.int64, device=self.device)
        self.light_of_prim[tri_ids] = torch.arange(len(tri_ids), device=self.device)
        self.light_of_prim[num_tri + sph_prims] = self.offsets[1] + torch.arange(len(sph_prims), device=self.device)
        lo, hi = scene.bounds()
        self.scene_radius = float((hi - lo).norm()) / 2 if self.count else 1.0
        self.sampler_name = light_sampler
        self.sampler = None
        if self.count:
            self.sampler = self._make_sampler(light_sampler)

    def with_split(self, split_lights: int, split_threshold: float = DEFAULT_SPLIT_THRESHOLD) -> LightSet:
        """This light set with other splitting options, sharing its lights and light BVH (no rebuild).

        Raises:
            ValueError: as the constructor, for the splitting options.
        """
        check_split_options(self.sampler_name, split_lights, split_threshold)
        out = copy.copy(self)
        out.split_lights, out.split_threshold = int(split_lights), float(split_threshold)
        return out

    # ------------------------------------------------------------------ construction
    def triangle_areas(self) -> torch.Tensor:
        """(T,) areas of the emissive triangles (computed once; every hit on one needs it for the pdf)."""
        areas = self.__dict__.get("_tri_area")
        if areas is None:
            e1, e2 = self.tri[:, 1] - self.tri[:, 0], self.tri[:, 2] - self.tri[:, 0]
            areas = self.__dict__["_tri_area"] = 0.5 * torch.linalg.cross(e1, e2).norm(dim=1)
        return areas

    def powers(self) -> torch.Tensor:
        """(K,) emitted power per light (of the luminance).

        ``pi A L`` for one-sided area lights, ``4 pi I`` for points, an environment's ``power(scene radius)``.
        """
        tri = math.pi * self.triangle_areas() * luminance(self.tri_radiance)
        sph = math.pi * 4 * math.pi * self.sph_radius**2 * luminance(self.sph_radiance)
        # pbrt-v4's SpotLight::Phi: the full cone to the beam, half of the ramp beyond (4 pi for points).
        cos_c, cos_b = torch.cos(self.pt_cutoff), torch.cos(self.pt_beam)
        pts = 2 * math.pi * ((1 - cos_b) + (cos_b - cos_c) / 2) * luminance(self.pt_intensity)
        dirs = math.pi * self.scene_radius**2 * luminance(self.dir_irradiance)
        env = [torch.as_tensor(float(e.power(self.scene_radius)), dtype=tri.dtype) for e in self.environments]
        env_t = torch.stack(env).to(self.device) if env else torch.zeros(0, dtype=tri.dtype, device=self.device)
        return torch.cat([tri, sph, pts, env_t, dirs]).double().clamp(min=0)

    def bounds(self) -> Any:
        """Per-light spatial and directional bounds for the light BVH (Conty and Kulla 2018)."""
        from torchrt.lights.light_bvh import LightBounds

        f = self.tri.dtype
        kw = {"device": self.device, "dtype": f}
        n_tri = torch.nn.functional.normalize(
            torch.linalg.cross(self.tri[:, 1] - self.tri[:, 0], self.tri[:, 2] - self.tri[:, 0]), dim=1
        )
        r = self.sph_radius[:, None]
        k_s, k_p = len(self.sph_radius), len(self.pt_position)
        k_e = len(self.environments) + len(self.dir_direction)  # environments, then directional lights
        zeros3 = torch.zeros((k_e, 3), **kw)
        lo = torch.cat([self.tri.amin(1), self.sph_center - r, self.pt_position, zeros3])
        hi = torch.cat([self.tri.amax(1), self.sph_center + r, self.pt_position, zeros3])
        z = torch.tensor([[0.0, 0.0, 1.0]], **kw)
        # Spot lights are bounded as points that emit everywhere: looser than their cone, never wrong.
        axis = torch.cat([n_tri, z.expand(k_s, 3), z.expand(k_p, 3), z.expand(k_e, 3)])
        cos_o = torch.cat([torch.ones(len(self.tri), **kw), -torch.ones(k_s + k_p + k_e, **kw)])
        cos_e = torch.cat([torch.zeros(len(self.tri) + k_s, **kw), torch.zeros(k_p + k_e, **kw)])
        infinite = (self.kind == _INF) | (self.kind == _DIR)
        return LightBounds(
            lo=lo, hi=hi, axis=axis, cos_theta_o=cos_o, cos_theta_e=cos_e, power=self.powers().to(f),
            two_sided=torch.zeros(self.count, dtype=torch.bool, device=self.device), infinite=infinite,
        )  # fmt: skip

    def _make_sampler(self, name: str) -> Any:
        if name == "bvh":
            return make_light_sampler(name, self.powers(), bounds=self.bounds())
        return make_light_sampler(name, self.powers())

    # ------------------------------------------------------------------ selection
    def _select(self, p: torch.Tensor, n: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        assert self.sampler is not None
        light, pmf = self.sampler.sample(u, p, n)  # every light sampler takes (u, p, n)
        return light, pmf.to(p.dtype)

    def selection_pmf(self, p: torch.Tensor, n: torch.Tensor, light: torch.Tensor) -> torch.Tensor:
        """Probability that :meth:`sample_li` at ``(p, n)`` chooses ``light`` (0 for -1).

        With splitting, the probability of ``light`` within its slot of :meth:`sample_li_split`
        (:func:`~torchrt.lights.light_bvh.split.split_pmf`).
        """
        if self.sampler is None:
            return torch.zeros(light.shape, dtype=p.dtype, device=p.device)
        li = light.clamp(min=0)
        if self.split_lights > 1:
            pmf = self.sampler.bvh.split_pmf(p, n, li, self.split_threshold, self.split_lights)
        else:
            pmf = self.sampler.pmf(li, p, n)
        return torch.where(light >= 0, pmf.to(p.dtype), torch.zeros_like(p[:, 0]))

    # ------------------------------------------------------------------ sampling
    def sample_li(self, p: torch.Tensor, n: torch.Tensor, u_select: torch.Tensor, u: torch.Tensor) -> LightSetSample:
        """A light sample for each shading point ``p`` with normal ``n`` (zeros: no normal).

        ``u_select`` (N,) chooses the light, ``u`` (N,2) the point on it. Lanes with no light
        (an empty set, or a BVH that finds none with importance) are invalid.
        """
        if self.count == 0 or p.shape[0] == 0:  # no light: every lane invalid
            none = torch.full((p.shape[0],), -1, dtype=torch.int64, device=p.device)
            return self._sample_chosen(p, none, torch.zeros_like(p[:, 0]), u)
        light, pmf = self._select(p, n, u_select)
        return self._sample_chosen(p, light, pmf, u)

    def sample_li_split(
        self, p: torch.Tensor, n: torch.Tensor, u_select: torch.Tensor, u: torch.Tensor
    ) -> tuple[LightSetSample, torch.Tensor]:
        """Up to ``split_lights`` light samples per shading point, one per node of the light BVH's split cut.

        The lights come from :func:`~torchrt.lights.light_bvh.split.sample_split` (one stochastic
        descent below every node of the cut at ``(p, n)``); ``u_select`` (N,) is rotated by
        multiples of the golden ratio for the other slots, and the point on the ``j``-th light uses
        ``u`` (N,2) rotated by ``j`` times the R2 generator (each slot's pair stays uniform). Each
        sample's ``pdf`` includes its slot's pmf, so ``sum_j f_j L_j / pdf_j`` over a point's
        samples estimates its direct light without bias (Conty Estevez and Kulla 2018, sec. 5).

        Returns:
            ``(samples, owner)``: a :class:`LightSetSample` with one row per occupied slot, and
            ``owner`` (S,) int64, the row of ``p`` each sample belongs to (ascending).
        """
        if self.split_lights == 1 or self.count == 0 or p.shape[0] == 0:
            return self.sample_li(p, n, u_select, u), torch.arange(p.shape[0], device=p.device)
        assert self.sampler is not None
        light, pmf, mask = self.sampler.bvh.sample_split(p, n, u_select, self.split_threshold, self.split_lights)
        owner, col = mask.nonzero(as_tuple=True)
        shift = torch.tensor(_R2, dtype=u.dtype, device=u.device) * col[:, None].to(u.dtype)
        u_slot = torch.remainder(u.index_select(0, owner) + shift, 1.0)
        sample = self._sample_chosen(p.index_select(0, owner), light[owner, col], pmf[owner, col].to(p.dtype), u_slot)
        return sample, owner

    def _sample_chosen(
        self, p: torch.Tensor, light: torch.Tensor, pmf: torch.Tensor, u: torch.Tensor
    ) -> LightSetSample:
        """Points on the chosen lights ``light`` (N,) (-1: none) chosen with probability ``pmf`` (N,)."""
        num = p.shape[0]
        dt, dev = p.dtype, p.device
        wi, rad, point, normal = (torch.zeros_like(p) for _ in range(4))
        pdf = torch.zeros(num, dtype=dt, device=dev)
        delta = torch.zeros(num, dtype=torch.bool, device=dev)
        finite = torch.ones(num, dtype=torch.bool, device=dev)
        valid = torch.zeros(num, dtype=torch.bool, device=dev)
        if num == 0 or self.count == 0:
            return LightSetSample(wi, rad, pdf, delta, point, normal, finite, valid)
        safe = light.clamp(min=0)
        kind = torch.where(light >= 0, self.kind.index_select(0, safe), -1)
        local = self.local.index_select(0, safe)
        counts = torch.bincount(kind + 1, minlength=_KINDS + 1).tolist()  # one host sync for every kind
        for k in range(_KINDS):
            if counts[k + 1] == 0:
                continue
            every = counts[k + 1] == num  # one kind for the whole batch: sampled in place
            idx = None if every else (kind == k).nonzero().flatten()
            pi, ui, li = (p, u, local) if idx is None else (p[idx], u[idx], local[idx])
            s = self._sample_kind(k, pi, ui, li)
            if idx is None:
                wi, rad, point, normal = s.wi, s.radiance.to(dt), s.point, s.normal
                pdf, valid = torch.where(s.valid, s.pdf, torch.zeros_like(s.pdf)).to(dt), s.valid
                delta, finite = s.delta, s.finite
                continue
            wi[idx], rad[idx], point[idx], normal[idx] = s.wi, s.radiance.to(dt), s.point, s.normal
            pdf[idx], valid[idx] = torch.where(s.valid, s.pdf, torch.zeros_like(s.pdf)).to(dt), s.valid
            delta[idx], finite[idx] = s.delta, s.finite
        pdf = pdf * pmf
        valid = valid & (pdf > 0)  # a non-finite radiance stays: the shader counts and drops its sample
        rad = torch.where(valid[:, None], rad, torch.zeros_like(rad))
        return LightSetSample(wi, rad, torch.where(valid, pdf, torch.zeros_like(pdf)), delta & valid, point, normal,
                              finite, valid)  # fmt: skip

    def _sample_kind(self, k: int, p: torch.Tensor, u: torch.Tensor, local: torch.Tensor) -> LightSetSample:
        """Sample lights of one kind ``k`` (index ``local`` within it) from points ``p``.

        The record's pdf is per unit solid angle at ``p``, without the selection probability, and
        is not yet zeroed where the sample is invalid.
        """
        n = p.shape[0]
        ones = torch.ones(n, dtype=torch.bool, device=p.device)
        if k == _TRI:
            t = self.tri.index_select(0, local)
            s = triangle_area_sample(p, t[:, 0], t[:, 1], t[:, 2], u)
            front = (s.normal * -s.wi).sum(1) > 0  # one-sided: the back emits nothing
            return LightSetSample(s.wi, self.tri_radiance.index_select(0, local), s.pdf, ~ones, s.point, s.normal,
                                  ones, s.valid & front)  # fmt: skip
        if k == _SPH:
            c, rr = self.sph_center.index_select(0, local), self.sph_radius.index_select(0, local)
            fn = sphere_cone_sample if self.sphere_sampling == "cone" else sphere_area_sample
            s = fn(p, c, rr, u)
            front = (s.normal * -s.wi).sum(1) > 0
            return LightSetSample(s.wi, self.sph_radiance.index_select(0, local), s.pdf, ~ones, s.point, s.normal,
                                  ones, s.valid & front)  # fmt: skip
        if k == _POINT:
            pos = self.pt_position.index_select(0, local)
            d = pos - p
            dist2 = (d * d).sum(1)
            wi = d / dist2.clamp(min=1e-30).sqrt()[:, None]
            falloff = spot_falloff(
                -(wi * self.pt_axis.index_select(0, local)).sum(1),
                self.pt_cutoff.index_select(0, local),
                self.pt_beam.index_select(0, local),
            )
            r = self.pt_intensity.index_select(0, local) * (falloff / dist2.clamp(min=1e-30))[:, None]
            return LightSetSample(wi, r, torch.ones_like(dist2), ones, pos, torch.zeros_like(p), ones,
                                  (dist2 > 0) & (falloff > 0))  # fmt: skip
        if k == _DIR:
            wi = -self.dir_direction.index_select(0, local).expand_as(p)
            r = self.dir_irradiance.index_select(0, local).expand_as(p)
            return LightSetSample(wi, r, torch.ones_like(p[:, 0]), ones, torch.zeros_like(p), torch.zeros_like(p),
                                  ~ones, ones)  # fmt: skip
        wi, r, pd = self._sample_env(local, u)
        return LightSetSample(wi, r, pd, ~ones, torch.zeros_like(p), torch.zeros_like(p), ~ones, pd > 0)

    def _sample_env(self, local: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(wi, radiance, pdf)`` of the environments ``local`` (N,), as :meth:`EnvironmentMap.sample` orders them."""
        wi = torch.zeros(len(local), 3, dtype=u.dtype, device=u.device)
        rad = torch.zeros_like(wi)
        pdf = torch.zeros_like(wi[:, 0])
        for j, env in enumerate(self.environments):
            idx = (local == j).nonzero().flatten()
            if idx.numel():
                w, r, pd = env.sample(u[idx])
                wi[idx], rad[idx], pdf[idx] = w.to(wi.dtype), r.to(wi.dtype), pd.to(wi.dtype)
        return wi, rad, pdf

    # ------------------------------------------------------------------ scoring hits
    def hit_emission(
        self,
        prim: torch.Tensor,
        x: torch.Tensor,
        ng: torch.Tensor,
        direction: torch.Tensor,
        prev_p: torch.Tensor,
        prev_n: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Radiance leaving hit points ``x`` (normal ``ng``) towards the ray's origin, and the light-sampling pdf.

        Args:
            prim: (N,) primitive ids hit (-1: a miss).
            x: (N,3) hit points.
            ng: (N,3) unit geometric normals there.
            direction: (N,3) unit ray directions.
            prev_p: (N,3) the previous path vertex (for the selection pmf and the pdf).
            prev_n: (N,3) its normal.

        Returns:
            ``(radiance (N,3), pdf (N,))``: pdf per unit solid angle at ``prev_p``, with the
            selection probability, for the MIS weight of the BSDF-sampled ray.
        """
        lut = self.light_of_prim
        light = torch.where(prim >= 0, lut[prim.clamp(min=0)], -1) if lut.numel() else torch.full_like(prim, -1)
        zero3 = torch.zeros_like(x)
        if self.count == 0:
            return zero3, torch.zeros_like(x[:, 0])
        is_light = light >= 0
        local = self.local[light.clamp(min=0)]
        kind = torch.where(is_light, self.kind[light.clamp(min=0)], -1)
        front = (ng * direction).sum(1) < 0
        rad = torch.zeros_like(x)
        pdf_dir = torch.zeros_like(x[:, 0])
        dist2 = ((x - prev_p) ** 2).sum(1)
        cos_l = (ng * direction).sum(1).abs().clamp(min=1e-30)
        tri = (kind == _TRI) & front
        if bool(tri.any()):
            li = local[tri]
            rad[tri] = self.tri_radiance[li]
            area = self.triangle_areas()[li].clamp(min=1e-30)
            pdf_dir[tri] = dist2[tri] / (cos_l[tri] * area)
        sph = (kind == _SPH) & front
        if bool(sph.any()):
            li = local[sph]
            c, r = self.sph_center[li], self.sph_radius[li]
            rad[sph] = self.sph_radiance[li]
            if self.sphere_sampling == "cone":
                from torchrt.lights.sampling import sphere_cone_pdf_of_hit

                pdf_dir[sph] = sphere_cone_pdf_of_hit(prev_p[sph], c, r, dist2[sph], cos_l[sph])
            else:
                pdf_dir[sph] = dist2[sph] / (cos_l[sph] * 4 * math.pi * r**2)
        pmf = self.selection_pmf(prev_p, prev_n, torch.where(tri | sph, light, -1))
        return rad, pdf_dir * pmf

    def escape_emission(
        self, direction: torch.Tensor, prev_p: torch.Tensor, prev_n: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Radiance of the infinite lights along escaping rays, and their combined light-sampling pdf."""
        rad = torch.zeros_like(direction)
        pdf = torch.zeros_like(direction[:, 0])
        for j, env in enumerate(self.environments):
            light = torch.full_like(direction[:, 0], self.offsets[3] + j, dtype=torch.int64)
            rad = rad + env.eval(direction).to(rad.dtype)
            pdf = pdf + env.pdf(direction).to(pdf.dtype) * self.selection_pmf(prev_p, prev_n, light)
        return rad, pdf

    @property
    def has_environment(self) -> bool:
        """Whether any infinite light exists (escaping rays carry radiance)."""
        return bool(self.environments)
