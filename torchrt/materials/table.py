"""Per-lane material dispatch: the scene's materials as one table the integrators query by id.

Every shape has a material (``scene.materials``; ``None`` means the default grey diffuse). The
table turns the :class:`~torchrt.scene.specs.MaterialSpec` list into ids and answers ``eval``,
``pdf`` and ``sample`` for lanes of mixed materials by grouping the lanes of each material and
calling that BSDF's pure functions (one group per material present in the batch).

Conventions are those of :mod:`torchrt.materials.bsdfs` (Mitsuba 3): local shading frame, +z
the shading normal, ``wo`` towards the viewer, ``eval`` includes ``|cos theta_i|``, ``pdf`` per
unit solid angle. Materials other than dielectrics and ``twosided`` are one-sided: black when
``wo`` lies below the shading normal, as in Mitsuba 3. ``twosided`` mirrors both directions into
the upper hemisphere before calling the material it wraps.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterator
from dataclasses import dataclass
from typing import Any

import torch

from torchrt.materials.record import BSDFSample
from torchrt.materials.textures import eval_texture, eval_texture_1
from torchrt.scene.specs import MaterialSpec, TextureSpec, parse_material

__all__ = ["BSDFSample", "MaterialTable", "albedo_texture"]

DEFAULT_SPEC = parse_material({"type": "diffuse", "reflectance": 0.5}, "default material")
#: What an emitting shape without a material gets (Mitsuba 3's ``Shape``: a diffuse BSDF of
#: reflectance 0), so that a light shows exactly its radiance and reflects nothing.
EMITTER_DEFAULT_SPEC = parse_material({"type": "diffuse", "reflectance": 0.0}, "default emitter material")


#: Per-lane colour parameters of a material kind: name -> (N,C) tensor (or (C,) for one material).
Colours = dict[str, torch.Tensor]


@dataclass(frozen=True)
class _Bsdf:
    """The three functions of one material kind, closed over its scalar parameters.

    Colour (tensor) parameters arrive per call, one row per lane, so that every material of a
    kind (say 1,000 diffuse materials of different reflectance) is shaded by one call.
    """

    eval: Callable[[torch.Tensor, torch.Tensor, Colours], torch.Tensor]
    pdf: Callable[[torch.Tensor, torch.Tensor, Colours], torch.Tensor]
    sample: Callable[[torch.Tensor, torch.Tensor, torch.Tensor, Colours], BSDFSample]
    #: True where every lobe is a delta (no light sampling helps): smooth conductors, smooth dielectrics.
    delta_only: bool


def _zeros3(wo: torch.Tensor, *_: Any) -> torch.Tensor:
    return torch.zeros_like(wo)


def _zeros1(wo: torch.Tensor, *_: Any) -> torch.Tensor:
    return torch.zeros_like(wo[:, 0])


def _opt(c: Colours, name: str, like: torch.Tensor) -> torch.Tensor | None:
    return c[name].to(like) if name in c else None


def _alpha(spec: MaterialSpec) -> Callable[[Colours, torch.Tensor], torch.Tensor | float]:
    """A rough material's roughness: its number, or per lane (N,) from a texture (``c["alpha"]``)."""
    given = spec.params.get("alpha", 0.0)
    if isinstance(given, TextureSpec):
        return lambda c, like: c["alpha"].to(like).clamp(min=1e-4)
    fixed = max(float(given), 1e-4)
    return lambda c, like: fixed


def _smooth_conductor(spec: MaterialSpec) -> _Bsdf:
    from torchrt.materials.bsdfs import conductor_fresnel

    def sample(wo: torch.Tensor, u_lobe: torch.Tensor, u: torch.Tensor, c: Colours) -> BSDFSample:
        wi = wo * torch.tensor([-1.0, -1.0, 1.0], dtype=wo.dtype, device=wo.device)
        valid = wo[:, 2] > 0
        eta, k = _opt(c, "eta", wo), _opt(c, "k", wo)
        tint = c["specular_reflectance"].to(wo)
        f = tint * (conductor_fresnel(wo[:, 2], eta, k) if eta is not None and k is not None else 1.0)
        weight = torch.where(valid[:, None], f.expand_as(wo), torch.zeros_like(wo))
        return BSDFSample(wi, weight, valid.to(wo.dtype), valid, valid.clone())

    return _Bsdf(_zeros3, _zeros1, sample, True)


def _diffuse(spec: MaterialSpec) -> _Bsdf:
    from torchrt.materials.bsdfs import diffuse_eval, diffuse_pdf, diffuse_sample

    return _Bsdf(
        lambda wo, wi, c: diffuse_eval(c["reflectance"].to(wo), wo, wi),
        lambda wo, wi, c: diffuse_pdf(wo, wi),
        lambda wo, ul, u, c: diffuse_sample(c["reflectance"].to(wo), wo, u),
        False,
    )


def _rough_conductor(spec: MaterialSpec) -> _Bsdf:
    from torchrt.materials.bsdfs import rough_conductor_eval, rough_conductor_pdf, rough_conductor_sample

    alpha = _alpha(spec)
    dist = spec.params.get("distribution", "ggx")
    vis = bool(spec.params.get("sample_visible", True))

    def eval_(wo: torch.Tensor, wi: torch.Tensor, c: Colours) -> torch.Tensor:
        f = rough_conductor_eval(alpha(c, wo), wo, wi, _opt(c, "eta", wo), _opt(c, "k", wo), dist)
        return c["specular_reflectance"].to(wo) * f

    def sample(wo: torch.Tensor, ul: torch.Tensor, u: torch.Tensor, c: Colours) -> BSDFSample:
        s = rough_conductor_sample(alpha(c, wo), wo, u, _opt(c, "eta", wo), _opt(c, "k", wo), dist, vis)
        return s._replace(weight=s.weight * c["specular_reflectance"].to(wo))

    return _Bsdf(eval_, lambda wo, wi, c: rough_conductor_pdf(alpha(c, wo), wo, wi, dist, vis), sample, False)


def _from_module(spec: MaterialSpec) -> _Bsdf:
    """Dielectrics and plastics, whose functions live in their own modules."""
    from torchrt.materials import dielectric, plastic

    p = spec.params
    eta = p["int_ior"] / p["ext_ior"]
    alpha_of = _alpha(spec)
    dist = p.get("distribution", "ggx")
    vis = bool(p.get("sample_visible", True))
    if spec.type == "dielectric":

        def sample(wo: torch.Tensor, ul: torch.Tensor, u: torch.Tensor, c: Colours) -> BSDFSample:
            return dielectric.dielectric_sample(eta, wo, ul)

        return _Bsdf(_zeros3, _zeros1, sample, True)
    if spec.type == "roughdielectric":
        return _Bsdf(
            lambda wo, wi, c: dielectric.rough_dielectric_eval(alpha_of(c, wo), eta, wo, wi, dist),
            lambda wo, wi, c: dielectric.rough_dielectric_pdf(alpha_of(c, wo), eta, wo, wi, dist, vis),
            lambda wo, ul, u, c: dielectric.rough_dielectric_sample(alpha_of(c, wo), eta, wo, ul, u, dist, vis),
            False,
        )

    def r(c: Colours, like: torch.Tensor) -> torch.Tensor:
        return c["diffuse_reflectance"].to(like)

    alpha = max(float(p.get("alpha", 0.0)), 1e-4)  # a plastic's roughness is a number (never a texture)

    if spec.type == "plastic":
        return _Bsdf(
            lambda wo, wi, c: plastic.plastic_eval(r(c, wo), eta, wo, wi),
            lambda wo, wi, c: plastic.plastic_pdf(r(c, wo), eta, wo, wi),
            lambda wo, ul, u, c: plastic.plastic_sample(r(c, wo), eta, wo, ul, u),
            False,
        )
    return _Bsdf(
        lambda wo, wi, c: plastic.rough_plastic_eval(r(c, wo), alpha, eta, wo, wi, dist),
        lambda wo, wi, c: plastic.rough_plastic_pdf(r(c, wo), alpha, eta, wo, wi, dist, vis),
        lambda wo, ul, u, c: plastic.rough_plastic_sample(r(c, wo), alpha, eta, wo, ul, u, dist, vis),
        False,
    )


def _twosided(spec: MaterialSpec) -> _Bsdf:
    inner = _make(spec.params["bsdf"])
    flip = torch.tensor([1.0, 1.0, -1.0])

    def up(w: torch.Tensor, below: torch.Tensor) -> torch.Tensor:
        return torch.where(below[:, None], w * flip.to(w), w)

    def eval_(wo: torch.Tensor, wi: torch.Tensor, c: Colours) -> torch.Tensor:
        below = wo[:, 2] < 0
        return inner.eval(up(wo, below), up(wi, below), c)

    def pdf(wo: torch.Tensor, wi: torch.Tensor, c: Colours) -> torch.Tensor:
        below = wo[:, 2] < 0
        return inner.pdf(up(wo, below), up(wi, below), c)

    def sample(wo: torch.Tensor, ul: torch.Tensor, u: torch.Tensor, c: Colours) -> BSDFSample:
        below = wo[:, 2] < 0
        s = inner.sample(up(wo, below), ul, u, c)
        return s._replace(wi=up(s.wi, below))

    return _Bsdf(eval_, pdf, sample, inner.delta_only)


def _make(spec: MaterialSpec) -> _Bsdf:
    if spec.type == "diffuse":
        return _diffuse(spec)
    if spec.type == "conductor":
        return _smooth_conductor(spec)
    if spec.type == "roughconductor":
        return _rough_conductor(spec)
    if spec.type == "twosided":
        return _twosided(spec)
    return _from_module(spec)


#: Parameters that only name where others came from (a conductor's ``material`` gave its eta and k).
_DESCRIPTIVE = frozenset({"material"})


def _textures(spec: MaterialSpec) -> dict[str, TextureSpec]:
    """The textured parameters of a material (of the one it wraps, for ``twosided``)."""
    if spec.type == "twosided":
        return _textures(spec.params["bsdf"])
    return {k: v for k, v in spec.params.items() if isinstance(v, TextureSpec)}


#: Parameters that take one number per lane (the others are colours).
_FLOAT_PARAMS = frozenset({"alpha"})


def _eval_textures(textures: dict[str, TextureSpec], uv: torch.Tensor) -> Colours:
    """Each textured parameter at ``uv``: (N,3) colours, or (N,) numbers for float parameters."""
    return {
        name: (eval_texture_1 if name in _FLOAT_PARAMS else eval_texture)(tex, uv) for name, tex in textures.items()
    }


def albedo_texture(spec: MaterialSpec) -> tuple[TextureSpec, torch.Tensor] | None:
    """The texture that colours a material's G-buffer albedo, and the factor it is multiplied by.

    Diffuse ``reflectance`` and plastic ``diffuse_reflectance`` as they are; a conductor's
    ``specular_reflectance`` times its normal-incidence Fresnel reflectance.
    """
    if spec.type == "twosided":
        return albedo_texture(spec.params["bsdf"])
    for name in ("reflectance", "diffuse_reflectance", "specular_reflectance"):
        tex = spec.params.get(name)
        if isinstance(tex, TextureSpec):
            if name != "specular_reflectance" or "eta" not in spec.params:
                return tex, torch.ones(3)
            eta, k = spec.params["eta"], spec.params["k"]
            return tex, ((eta - 1) ** 2 + k**2) / ((eta + 1) ** 2 + k**2)
    return None


def _kind(spec: MaterialSpec) -> tuple[Hashable, Colours]:
    """A material's kind (its type and scalar parameters) and its colour (tensor) parameters.

    Materials of one kind share one :class:`_Bsdf`; their colours are stacked into a table.
    ``twosided`` takes the kind and colours of the material it wraps.
    """
    if spec.type == "twosided":
        inner, colours = _kind(spec.params["bsdf"])
        return ("twosided", inner), colours
    key: list[Hashable] = [spec.type]
    colours: Colours = {}
    for name, value in sorted(spec.params.items()):
        if name in _DESCRIPTIVE:
            continue
        if isinstance(value, TextureSpec):
            key.append((name, "texture", id(value)))  # textured materials are kinds of their own
        elif isinstance(value, torch.Tensor):
            colours[name] = value.detach().reshape(-1)
            key.append((name, tuple(colours[name].shape)))
        else:
            key.append((name, value if isinstance(value, Hashable) else repr(value)))
    return tuple(key), colours


def _regularized_spec(spec: MaterialSpec, alpha: float) -> MaterialSpec:
    """The spec with its delta lobes made GGX lobes of roughness ``alpha`` (the same object if it has none)."""
    p = dict(spec.params)
    if spec.type == "conductor":
        return MaterialSpec("roughconductor", {**p, "alpha": alpha, "distribution": "ggx"}, spec.albedo)
    if spec.type in ("dielectric", "plastic"):
        return MaterialSpec(f"rough{spec.type}", {**p, "alpha": alpha, "distribution": "ggx"}, spec.albedo)
    if spec.type == "twosided":
        inner = _regularized_spec(p["bsdf"], alpha)
        return spec if inner is p["bsdf"] else MaterialSpec("twosided", {"bsdf": inner}, spec.albedo)
    return spec


class MaterialTable:
    """The materials of a scene, indexed by material id, with a shape -> material map.

    Materials are grouped by kind (type and scalar parameters, :func:`_kind`): a batch is shaded
    by one call per kind present in it, with each lane's colour parameters gathered from the
    kind's stacked table, so a scene with 1,000 differently coloured diffuse materials costs what
    one diffuse material does.

    Args:
        specs: one material spec (or ``None``) per shape, in shape order. ``None`` is the default
            grey diffuse (reflectance 0.5), or black diffuse for a shape that emits (``emitters``).
        device: where the id tensors live.
        emitters: per shape, its area emitter or ``None`` (what decides the default material).
    """

    def __init__(
        self, specs: list[MaterialSpec | None], device: torch.device | str = "cpu", emitters: list[Any] | None = None
    ) -> None:
        unique: list[MaterialSpec] = []
        ids: list[int] = []
        index_of: dict[int, int] = {}  # id() of a spec object -> its slot (one material per object)
        emits = list(emitters) if emitters is not None else [None] * len(specs)
        for given, emitter in zip(specs, emits, strict=True):
            spec = given if given is not None else (DEFAULT_SPEC if emitter is None else EMITTER_DEFAULT_SPEC)
            if id(spec) not in index_of:
                index_of[id(spec)] = len(unique)
                unique.append(spec)
            ids.append(index_of[id(spec)])
        if not unique:
            unique.append(DEFAULT_SPEC)
        self._setup(unique, torch.tensor(ids, dtype=torch.int64, device=device))

    def _setup(self, specs: list[MaterialSpec], shape_material: torch.Tensor) -> None:
        device = shape_material.device
        self.specs = specs
        self.shape_material = shape_material
        keys: dict[Hashable, int] = {}
        kind_of, row_of = [], []
        members: list[list[Colours]] = []
        for spec in specs:
            key, colours = _kind(spec)
            if key not in keys:
                keys[key] = len(members)
                members.append([])
            kind_of.append(keys[key])
            row_of.append(len(members[keys[key]]))
            members[keys[key]].append(colours)
        first = {k: i for i, k in reversed(list(enumerate(kind_of)))}
        self._kinds = [_make(specs[first[k]]) for k in range(len(members))]
        self._kind_textures = [_textures(specs[first[k]]) for k in range(len(members))]
        self._textured = torch.tensor([bool(_textures(s)) for s in specs], dtype=torch.bool, device=device)
        self._kind_colours = [
            {name: torch.stack([m[name] for m in rows]).to(device) for name in rows[0]} for rows in members
        ]
        self._kind_of = torch.tensor(kind_of, dtype=torch.int64, device=device)
        self._row_of = torch.tensor(row_of, dtype=torch.int64, device=device)
        self._albedo = torch.stack([s.albedo.float() for s in specs]).to(device)
        self._delta_only = torch.tensor([self._kinds[k].delta_only for k in kind_of], device=device)

    @property
    def has_textures(self) -> bool:
        """Whether any material is textured (shading then needs each lane's uv)."""
        return bool(self._textured.any())

    @property
    def num_kinds(self) -> int:
        """How many distinct material kinds (one BSDF call each per batch) the table holds."""
        return len(self._kinds)

    @property
    def num_regularized(self) -> int:
        """Materials whose regularized copy differs (0 unless built by :meth:`with_regularized`)."""
        return getattr(self, "_num_regularized", 0)

    def with_regularized(self, alpha: float) -> MaterialTable:
        """This table plus, at ids ``m + M``, copies whose delta lobes are GGX lobes of roughness ``alpha``.

        Path regularization (Kaplanyan and Dachsbacher 2013): a mirror becomes a rough conductor,
        a smooth dielectric a rough dielectric and a smooth plastic a rough plastic, all of
        roughness ``alpha``; other materials are copied unchanged. The path tracer switches a lane
        to the copy after its first non-delta bounce (:meth:`regularized_id`).
        """
        table = MaterialTable.__new__(MaterialTable)
        reg = [_regularized_spec(s, alpha) for s in self.specs]
        table._setup([*self.specs, *reg], self.shape_material)
        table._num_regularized = sum(r is not s for r, s in zip(reg, self.specs, strict=True))
        return table

    def regularized_id(self, mat: torch.Tensor, flag: torch.Tensor) -> torch.Tensor:
        """Material ids switched to their regularized copy where ``flag`` (tables from :meth:`with_regularized`)."""
        half = len(self.specs) // 2
        return torch.where(flag & (mat >= 0), mat + half, mat)

    def material_of(self, shape_id: torch.Tensor) -> torch.Tensor:
        """Material ids of shapes (-1 stays -1)."""
        if self.shape_material.numel() == 0:
            return torch.zeros_like(shape_id)
        return torch.where(shape_id >= 0, self.shape_material.index_select(0, shape_id.clamp(min=0)), -1)

    def albedo(self, mat: torch.Tensor, uv: torch.Tensor | None = None) -> torch.Tensor:
        """(N,3) G-buffer albedo (diffuse reflectance, or the specular colour of metals; 0 for -1).

        Textured materials give their texture's colour at ``uv`` (N,2); without ``uv``, its mean.
        """
        safe = mat.clamp(min=0)
        a = self._albedo.index_select(0, safe)
        if uv is not None and bool(self._textured.any()):
            for m in self._textured.nonzero().flatten().tolist():
                found = albedo_texture(self.specs[m])
                lanes = (mat == m).nonzero().flatten() if found is not None else None
                if lanes is not None and lanes.numel():
                    tex, factor = found  # type: ignore[misc]
                    value = eval_texture(tex, uv.index_select(0, lanes)) * factor.to(uv)
                    a = a.index_copy(0, lanes, value.to(a.dtype))
        return torch.where((mat >= 0)[:, None], a, torch.zeros_like(a))

    def delta_only(self, mat: torch.Tensor) -> torch.Tensor:
        """(N,) True where the material has only delta lobes (next-event estimation cannot help)."""
        return self._delta_only.index_select(0, mat.clamp(min=0)) & (mat >= 0)

    def _groups(
        self, mat: torch.Tensor, uv: torch.Tensor | None = None
    ) -> Iterator[tuple[_Bsdf, torch.Tensor | None, Colours]]:
        """Per kind present: its BSDF, the lanes (None: every lane) and their colour rows.

        One host synchronisation (the per-kind lane counts) per call; a batch of one kind is
        shaded in place, without gathering or scattering lanes.
        """
        n = mat.shape[0]
        if n == 0:
            return
        safe = mat.clamp(min=0)
        kind = torch.where(mat >= 0, self._kind_of.index_select(0, safe), -1)
        if len(self._kinds) == 1:
            missing = int((kind < 0).sum())
            counts = [missing, n - missing]
        else:
            counts = torch.bincount(kind + 1, minlength=len(self._kinds) + 1).tolist()
        rows = self._row_of.index_select(0, safe)
        for k, count in enumerate(counts[1:]):
            if count == 0:
                continue
            table = self._kind_colours[k]
            textures = self._kind_textures[k]
            if textures and uv is None:
                raise ValueError("a textured material needs the lanes' uv coordinates")
            if count == n:
                single = next(iter(table.values())).shape[0] == 1 if table else True
                colours = {name: t[0] if single else t.index_select(0, rows) for name, t in table.items()}
                colours |= _eval_textures(textures, uv)  # type: ignore[arg-type]
                yield self._kinds[k], None, colours
                continue
            idx = (kind == k).nonzero().flatten()
            if table and next(iter(table.values())).shape[0] == 1:
                colours = {name: t[0] for name, t in table.items()}
            else:
                r = rows.index_select(0, idx)
                colours = {name: t.index_select(0, r) for name, t in table.items()}
            if textures:
                lanes_uv = uv.index_select(0, idx)  # type: ignore[union-attr]
                colours |= _eval_textures(textures, lanes_uv)
            yield self._kinds[k], idx, colours

    def eval(
        self, mat: torch.Tensor, wo: torch.Tensor, wi: torch.Tensor, uv: torch.Tensor | None = None
    ) -> torch.Tensor:
        """(N,3) ``f(wo, wi) |cos theta_i|`` per lane (0 for material -1); ``uv`` (N,2) for textured materials."""
        return self.eval_pdf(mat, wo, wi, with_pdf=False, uv=uv)[0]

    def pdf(
        self, mat: torch.Tensor, wo: torch.Tensor, wi: torch.Tensor, uv: torch.Tensor | None = None
    ) -> torch.Tensor:
        """(N,) solid-angle density with which :meth:`sample` would choose ``wi``."""
        out = torch.zeros_like(wo[:, 0])
        for bsdf, idx, c in self._groups(mat, uv):
            if idx is None:
                out = bsdf.pdf(wo, wi, c).to(out.dtype)
            else:
                out[idx] = bsdf.pdf(wo[idx], wi[idx], c).to(out.dtype)
        return out

    def eval_pdf(
        self, mat: torch.Tensor, wo: torch.Tensor, wi: torch.Tensor, with_pdf: bool = True,
        uv: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """:meth:`eval` and (if ``with_pdf``) :meth:`pdf` of the same lanes, grouped once."""
        f = torch.zeros_like(wo)
        pdf = torch.zeros_like(wo[:, 0]) if with_pdf else None
        for bsdf, idx, c in self._groups(mat, uv):
            if idx is None:
                f = bsdf.eval(wo, wi, c).to(f.dtype).expand_as(wo)
                if pdf is not None:
                    pdf = bsdf.pdf(wo, wi, c).to(pdf.dtype)
            else:
                f[idx] = bsdf.eval(wo[idx], wi[idx], c).to(f.dtype)
                if pdf is not None:
                    pdf[idx] = bsdf.pdf(wo[idx], wi[idx], c).to(pdf.dtype)
        return f, pdf  # a non-finite value is a bug of a BSDF to fix, never zeroed here

    def sample(
        self, mat: torch.Tensor, wo: torch.Tensor, u_lobe: torch.Tensor, u: torch.Tensor, uv: torch.Tensor | None = None
    ) -> BSDFSample:
        """Sample ``wi`` per lane with the lane's material; invalid lanes have weight 0 and pdf 0."""
        n = wo.shape[0]
        wi, weight = torch.zeros_like(wo), torch.zeros_like(wo)
        pdf = torch.zeros_like(wo[:, 0])
        valid = torch.zeros(n, dtype=torch.bool, device=wo.device)
        delta = torch.zeros(n, dtype=torch.bool, device=wo.device)
        for bsdf, idx, c in self._groups(mat, uv):
            if idx is None:
                s = bsdf.sample(wo, u_lobe, u, c)
                wi, weight, pdf = s.wi.to(wo.dtype), s.weight.to(wo.dtype).expand_as(wo), s.pdf.to(wo.dtype)
                valid, delta = s.valid, s.delta
                continue
            s = bsdf.sample(wo[idx], u_lobe[idx], u[idx], c)
            wi[idx], weight[idx], pdf[idx] = s.wi.to(wo.dtype), s.weight.to(wo.dtype), s.pdf.to(wo.dtype)
            valid[idx], delta[idx] = s.valid, s.delta
        ok = valid & torch.isfinite(weight).all(1) & torch.isfinite(wi).all(1) & (pdf > 0)
        weight = torch.where(ok[:, None], weight, torch.zeros_like(weight))
        return BSDFSample(wi, weight, torch.where(ok, pdf, torch.zeros_like(pdf)), ok, delta & ok)
