"""Validated descriptions of materials and emitters, parsed from scene files.

The BSDFs and lights that evaluate them arrive with the path tracer; this module fixes their
parameters, defaults and error messages now, so that every scene file is checked at load time.
Parameter names follow Mitsuba 3's plugins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import torch

from torchrt.scene.ior import IOR

__all__ = [
    "IOR", "METALS", "EmitterSpec", "MaterialSpec", "Params", "SpecError", "TextureSpec", "parse_emitter",
    "parse_material",
]  # fmt: skip


class SpecError(ValueError):
    """Raised with a message that starts with the key path of the bad value."""


#: RGB fits of conductor eta and k for named metals (``none``: a perfect mirror).
METALS = {
    "Au": ((0.143, 0.374, 1.442), (3.983, 2.385, 1.603)),
    "Ag": ((0.155, 0.117, 0.138), (4.828, 3.122, 2.147)),
    "Cu": ((0.200, 0.924, 1.102), (3.912, 2.452, 2.142)),
    "Al": ((1.657, 0.880, 0.521), (9.224, 6.270, 4.837)),
}

_DISTRIBUTIONS = ("ggx", "beckmann")


class Params(dict[str, Any]):
    """A spec's parameters: a dict that refuses to change, so no scene renders with tables made from stale ones.

    A scene's material and light tables are made once from its specs (:meth:`torchrt.scene.Scene.cached`)
    and made again when an entry of ``scene.materials``, ``scene.shape_emitters`` or ``scene.emitters``
    is replaced; an edit inside a spec would go unseen, so it raises instead. (A tensor of a spec changed
    in place is not seen either: call ``scene.touch()`` after one.)

    Example:
        >>> from dataclasses import replace
        >>> red = parse_material({"type": "diffuse", "reflectance": [0.6, 0.1, 0.1]}, "red")
        >>> red.params["reflectance"] = torch.ones(3)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        TypeError: a spec's params are read-only; make a new spec (dataclasses.replace(spec, params=...
        >>> brighter = replace(red, params={**red.params, "reflectance": 1.5 * red.params["reflectance"]})
        >>> [round(v, 2) for v in brighter.params["reflectance"].tolist()], type(brighter.params).__name__
        ([0.9, 0.15, 0.15], 'Params')
    """

    def _refuse(self, *args: Any, **kwargs: Any) -> Any:
        key = repr(args[0]) if args and isinstance(args[0], str) else "..."
        raise TypeError(
            f"a spec's params are read-only; make a new spec (dataclasses.replace(spec, params={{**spec.params, "
            f"{key}: ...}})) and assign it to scene.materials[i] (or shape_emitters[i], emitters[i])"
        )

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _refuse  # type: ignore[assignment]

    def _fill(self, **values: Any) -> None:
        """Complete a spec the loader has just parsed (a bitmap's pixels, a resolved file name); nothing else may."""
        for key, value in values.items():
            dict.__setitem__(self, key, value)

    def __reduce__(self) -> tuple[Any, ...]:
        return (Params, (dict(self),))  # pickle and deepcopy build it whole, without __setitem__

    def __copy__(self) -> Params:
        return Params(self)


def _read_only(spec: Any) -> None:
    if not isinstance(spec.params, Params):
        object.__setattr__(spec, "params", Params(spec.params))


@dataclass(frozen=True)
class MaterialSpec:
    """A material: its Mitsuba type name and resolved parameters (colours as (3,) float tensors).

    Attributes:
        type: one of :data:`MATERIAL_TYPES`.
        params: resolved parameters with defaults filled in.
        albedo: (3,) preview colour (diffuse reflectance, or normal-incidence reflectance).
    """

    type: str
    params: dict[str, Any] = field(default_factory=dict)
    albedo: torch.Tensor = field(default_factory=lambda: torch.full((3,), 0.5))

    def __post_init__(self) -> None:
        _read_only(self)


@dataclass(frozen=True)
class EmitterSpec:
    """An emitter: ``area`` (on a shape), ``point``, ``constant`` or ``envmap``, with parameters."""

    type: str
    params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _read_only(self)


@dataclass(frozen=True)
class TextureSpec:
    """A spatially varying colour, Mitsuba 3's ``checkerboard`` or ``bitmap``, evaluated at a hit's uv.

    Attributes:
        type: ``"checkerboard"`` or ``"bitmap"``.
        params: ``to_uv`` a (3,3) float64 affine map of uv (identity); ``checkerboard``: ``color0``
            (0.4) and ``color1`` (0.2) as (3,) tensors; ``bitmap``: ``filename``, ``raw``,
            ``filter_type``, ``wrap_mode``, and ``data``, the (H,W,3) linear pixels once loaded.
    """

    type: str
    params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _read_only(self)

    def mean(self) -> torch.Tensor:
        """(3,) the texture's average colour (the material's preview albedo; grey for a bitmap not yet read)."""
        if self.type == "bitmap":
            data = self.params.get("data")
            return data.reshape(-1, 3).mean(0).float() if data is not None else torch.full((3,), 0.5)
        return 0.5 * (self.params["color0"] + self.params["color1"])


def _to_uv(x: Any, what: str) -> torch.Tensor:
    """A 2D affine map of uv: ``{"scale": s | [sx, sy]}`` and/or ``{"offset": [dx, dy]}`` as a list, or a 3x3 matrix."""
    m = torch.eye(3, dtype=torch.float64)
    if x is None:
        return m
    if isinstance(x, list) and len(x) == 3 and all(isinstance(r, list) and len(r) == 3 for r in x):
        return torch.tensor([[_number(v, what) for v in r] for r in x], dtype=torch.float64)
    steps = x if isinstance(x, list) else [x]
    for step in steps:
        if not isinstance(step, dict) or len(step) != 1 or next(iter(step)) not in ("scale", "offset"):
            raise SpecError(f"{what}: expected a 3x3 matrix or a list of {{'scale': ...}} / {{'offset': [du, dv]}}")
        (kind, v), = step.items()
        t = torch.eye(3, dtype=torch.float64)
        if kind == "scale":
            pair = [v, v] if isinstance(v, int | float) else v
            if not isinstance(pair, list) or len(pair) != 2:
                raise SpecError(f"{what}.scale: expected a number or [su, sv], got {v!r}")
            t[0, 0], t[1, 1] = _number(pair[0], f"{what}.scale"), _number(pair[1], f"{what}.scale")
        else:
            if not isinstance(v, list) or len(v) != 2:
                raise SpecError(f"{what}.offset: expected [du, dv], got {v!r}")
            t[0, 2], t[1, 2] = _number(v[0], f"{what}.offset"), _number(v[1], f"{what}.offset")
        m = t @ m
    return m


TEXTURE_TYPES = ("bitmap", "checkerboard")
#: ``bitmap``'s options with Mitsuba 3's defaults first.
FILTER_TYPES = ("bilinear", "nearest")
WRAP_MODES = ("repeat", "mirror", "clamp")


def _bitmap(d: dict[str, Any], what: str) -> TextureSpec:
    """Mitsuba 3's ``bitmap``: ``filename`` (read when the scene loads), ``raw``, ``filter_type``, ``wrap_mode``."""
    _check_keys(d, {"filename", "raw", "filter_type", "wrap_mode", "to_uv"}, what)
    if not isinstance(d.get("filename"), str):
        raise SpecError(f"{what}.filename: a bitmap texture needs a filename (PNG, JPEG or EXR)")
    raw = d.get("raw", False)
    if not isinstance(raw, bool):
        raise SpecError(f"{what}.raw: expected true or false, got {raw!r}")
    options = {}
    for key, allowed in (("filter_type", FILTER_TYPES), ("wrap_mode", WRAP_MODES)):
        value = d.get(key, allowed[0])
        if value not in allowed:
            raise SpecError(f"{what}.{key}: {value!r} is not one of {', '.join(allowed)}")
        options[key] = value
    return TextureSpec("bitmap", {"filename": d["filename"], "raw": raw, **options,
                                  "to_uv": _to_uv(d.get("to_uv"), f"{what}.to_uv")})  # fmt: skip


def _texture(d: dict[str, Any], what: str) -> TextureSpec:
    if d.get("type") not in TEXTURE_TYPES:
        raise SpecError(f"{what}.type: unknown texture {d.get('type')!r}; known: {', '.join(TEXTURE_TYPES)}")
    if d["type"] == "bitmap":
        return _bitmap(d, what)
    _check_keys(d, {"color0", "color1", "to_uv"}, what)
    return TextureSpec("checkerboard", {
        "color0": _color(d.get("color0", 0.4), f"{what}.color0"),
        "color1": _color(d.get("color1", 0.2), f"{what}.color1"),
        "to_uv": _to_uv(d.get("to_uv"), f"{what}.to_uv"),
    })  # fmt: skip


def _color_or_texture(
    d: dict[str, Any], key: str, default: Any, what: str, bounded: bool = True
) -> torch.Tensor | TextureSpec:
    """A colour (in [0, 1] if ``bounded``) or a texture of such colours (a dict with a ``type``)."""
    where = f"{what}.{key}"
    if isinstance(d.get(key), dict):
        tex = _texture(d[key], where)
        for name in ("color0", "color1") if tex.type == "checkerboard" else ():
            if bool((tex.params[name] > 1).any()):
                raise SpecError(f"{where}.{name}: must be <= 1 (energy conservation)")
        return tex
    r = _color(d.get(key, default), where)
    if bounded and bool((r > 1).any()):
        raise SpecError(f"{where}: must be <= 1 (energy conservation), got {r.tolist()}")
    return r


def _albedo_of(x: torch.Tensor | TextureSpec) -> torch.Tensor:
    """(3,) preview colour of a colour or texture parameter."""
    return x.mean() if isinstance(x, TextureSpec) else x


def _color(x: Any, what: str) -> torch.Tensor:
    if isinstance(x, bool) or not (isinstance(x, int | float) or (isinstance(x, list | tuple) and len(x) == 3)):
        raise SpecError(f"{what}: expected a number or [r, g, b], got {x!r}")
    try:
        t = torch.tensor([float(x)] * 3 if isinstance(x, int | float) else [float(v) for v in x])
    except (TypeError, ValueError):
        raise SpecError(f"{what}: expected a number or [r, g, b], got {x!r}") from None
    if not bool(torch.isfinite(t).all()) or bool((t < 0).any()):
        raise SpecError(f"{what}: colour values must be finite and >= 0, got {x!r}")
    return t


def _number(x: Any, what: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x) or not lo <= x <= hi:
        raise SpecError(f"{what}: expected a number in [{lo}, {hi}], got {x!r}")
    return float(x)


def _ior(x: Any, what: str) -> float:
    if isinstance(x, str):
        if x not in IOR:
            raise SpecError(f"{what}: unknown IOR name {x!r}; known: {', '.join(sorted(IOR))}")
        return IOR[x]
    return _number(x, what, 1.0, 10.0)


def _check_keys(d: dict[str, Any], allowed: set[str], what: str) -> None:
    extra = sorted(set(d) - allowed - {"type"})
    if extra:
        raise SpecError(
            f"{what}.{extra[0]}: unknown key for type {d.get('type')!r}; allowed: {', '.join(sorted(allowed))}"
        )


#: The keys every rough BSDF adds to its smooth counterpart's.
_ROUGH_KEYS = {"alpha", "distribution", "sample_visible"}


def _rough(d: dict[str, Any], what: str, out: dict[str, Any], alpha_texture: bool = False) -> None:
    """``alpha`` (a texture too where Mitsuba 3 lets one drive it), ``distribution``, ``sample_visible``."""
    if isinstance(d.get("alpha"), dict):
        if not alpha_texture:
            raise SpecError(f"{what}.alpha: this material's roughness cannot be a texture (Mitsuba 3's "
                            "roughplastic takes a number); textured alpha: roughconductor, roughdielectric")
        out["alpha"] = _color_or_texture(d, "alpha", 0.1, what)
    else:
        out["alpha"] = _number(d.get("alpha", 0.1), f"{what}.alpha", 0.0, 1.0)
    dist = d.get("distribution", "ggx")
    if dist not in _DISTRIBUTIONS:
        raise SpecError(f"{what}.distribution: {dist!r} is not one of {', '.join(_DISTRIBUTIONS)}")
    out["distribution"] = dist
    visible = d.get("sample_visible", True)
    if not isinstance(visible, bool):
        raise SpecError(f"{what}.sample_visible: expected true or false, got {visible!r}")
    out["sample_visible"] = visible


def _conductor(d: dict[str, Any], what: str, rough: bool) -> MaterialSpec:
    _check_keys(
        d, {"material", "eta", "k", "specular_reflectance"} | (_ROUGH_KEYS if rough else set()), what
    )
    out: dict[str, Any] = {}
    if "eta" in d or "k" in d:
        if "material" in d:
            raise SpecError(f"{what}: give either 'material' or 'eta' and 'k', not both")
        out["eta"], out["k"] = _color(d.get("eta", 0.0), f"{what}.eta"), _color(d.get("k", 1.0), f"{what}.k")
    else:
        name = d.get("material", "none")
        if name != "none" and name not in METALS:
            raise SpecError(f"{what}.material: unknown metal {name!r}; known: none, {', '.join(sorted(METALS))}")
        out["material"] = name
        if name != "none":
            out["eta"], out["k"] = torch.tensor(METALS[name][0]), torch.tensor(METALS[name][1])
    out["specular_reflectance"] = _color_or_texture(d, "specular_reflectance", 1.0, what, bounded=False)
    if rough:
        _rough(d, what, out, alpha_texture=True)
    if "eta" in out:
        eta, k = out["eta"], out["k"]
        albedo = ((eta - 1) ** 2 + k**2) / ((eta + 1) ** 2 + k**2)
    else:
        albedo = torch.ones(3)
    kind = "roughconductor" if rough else "conductor"
    return MaterialSpec(kind, out, albedo * _albedo_of(out["specular_reflectance"]))


def _dielectric(d: dict[str, Any], what: str, rough: bool) -> MaterialSpec:
    _check_keys(d, {"int_ior", "ext_ior"} | (_ROUGH_KEYS if rough else set()), what)
    out = {
        "int_ior": _ior(d.get("int_ior", "bk7"), f"{what}.int_ior"),
        "ext_ior": _ior(d.get("ext_ior", "air"), f"{what}.ext_ior"),
    }
    if rough:
        _rough(d, what, out, alpha_texture=True)
    return MaterialSpec("roughdielectric" if rough else "dielectric", out, torch.full((3,), 0.9))


def _plastic(d: dict[str, Any], what: str, rough: bool) -> MaterialSpec:
    _check_keys(
        d, {"diffuse_reflectance", "int_ior", "ext_ior"} | (_ROUGH_KEYS if rough else set()), what
    )
    out: dict[str, Any] = {
        "diffuse_reflectance": _color_or_texture(d, "diffuse_reflectance", 0.5, what),
        "int_ior": _ior(d.get("int_ior", 1.49), f"{what}.int_ior"),
        "ext_ior": _ior(d.get("ext_ior", "air"), f"{what}.ext_ior"),
    }
    if rough:
        _rough(d, what, out)
    return MaterialSpec("roughplastic" if rough else "plastic", out, _albedo_of(out["diffuse_reflectance"]))


def _diffuse(d: dict[str, Any], what: str) -> MaterialSpec:
    _check_keys(d, {"reflectance"}, what)
    r = _color_or_texture(d, "reflectance", 0.5, what)
    return MaterialSpec("diffuse", {"reflectance": r}, _albedo_of(r))


def _mirror(d: dict[str, Any], what: str) -> MaterialSpec:
    _check_keys(d, set(), what)
    return MaterialSpec("conductor", {"material": "none", "specular_reflectance": torch.ones(3)}, torch.ones(3))


def _twosided(d: dict[str, Any], what: str) -> MaterialSpec:
    _check_keys(d, {"bsdf"}, what)
    if "bsdf" not in d:
        raise SpecError(f"{what}.bsdf: a twosided material needs the material it wraps")
    inner = parse_material(d["bsdf"], f"{what}.bsdf")
    if inner.type == "twosided":
        raise SpecError(f"{what}.bsdf: twosided cannot wrap twosided")
    return MaterialSpec("twosided", {"bsdf": inner}, inner.albedo)


_MATERIALS = {
    "diffuse": _diffuse,
    "conductor": lambda d, w: _conductor(d, w, False),
    "roughconductor": lambda d, w: _conductor(d, w, True),
    "dielectric": lambda d, w: _dielectric(d, w, False),
    "roughdielectric": lambda d, w: _dielectric(d, w, True),
    "plastic": lambda d, w: _plastic(d, w, False),
    "roughplastic": lambda d, w: _plastic(d, w, True),
    "mirror": _mirror,
    "twosided": _twosided,
}
MATERIAL_TYPES = tuple(_MATERIALS)


def parse_material(d: Any, what: str) -> MaterialSpec:
    """Validate a material dict (see docs/scene-format.md); ``what`` is its key path for messages.

    Example:
        >>> parse_material({"type": "diffuse", "reflectance": [0.2, 0.4, 0.6]}, "materials.red").albedo.tolist()
        [0.20000000298023224, 0.4000000059604645, 0.6000000238418579]
    """
    if not isinstance(d, dict) or "type" not in d:
        raise SpecError(f"{what}: a material is a dict with a 'type' (one of {', '.join(MATERIAL_TYPES)})")
    if d["type"] not in _MATERIALS:
        raise SpecError(f"{what}.type: unknown material {d['type']!r}; known: {', '.join(MATERIAL_TYPES)}")
    return _MATERIALS[d["type"]](d, what)


_EMITTER_KEYS = {
    "area": {"radiance"},
    "point": {"position", "intensity"},
    "spot": {"position", "direction", "target", "intensity", "cutoff_angle", "beam_width"},
    "directional": {"direction", "irradiance"},
    "constant": {"radiance"},
    "envmap": {"filename", "scale", "to_world"},
}


def _vector3(x: Any, what: str) -> torch.Tensor:
    if not isinstance(x, list | tuple) or len(x) != 3:
        raise SpecError(f"{what}: expected [x, y, z], got {x!r}")
    return torch.tensor([_number(v, what) for v in x], dtype=torch.float64)


def _unit(v: torch.Tensor, what: str) -> torch.Tensor:
    norm = float(v.norm())
    if not norm > 0:
        raise SpecError(f"{what}: a direction must not be zero")
    return v / norm


def _spot(d: dict[str, Any], what: str, out: dict[str, Any]) -> None:
    """Mitsuba 3's ``spot``: ``cutoff_angle`` 20 degrees, ``beam_width`` 3/4 of it, pointing along ``direction``."""
    if "position" not in d:
        raise SpecError(f"{what}.position: a spot light needs a position")
    out["position"] = _vector3(d["position"], f"{what}.position")
    if "direction" in d and "target" in d:
        raise SpecError(f"{what}: give direction or target, not both")
    if "target" in d:
        direction = _vector3(d["target"], f"{what}.target") - out["position"]
    else:
        direction = _vector3(d.get("direction", [0.0, 0.0, 1.0]), f"{what}.direction")
    out["direction"] = _unit(direction, f"{what}.direction")
    out["intensity"] = _color(d.get("intensity", 1.0), f"{what}.intensity")
    out["cutoff_angle"] = _number(d.get("cutoff_angle", 20.0), f"{what}.cutoff_angle", 1e-3, 180.0)
    out["beam_width"] = _number(
        d.get("beam_width", out["cutoff_angle"] * 0.75), f"{what}.beam_width", 0.0, out["cutoff_angle"]
    )


def parse_emitter(
    d: Any, what: str, allowed: tuple[str, ...] = ("point", "spot", "directional", "constant", "envmap")
) -> EmitterSpec:
    """Validate an emitter dict; ``allowed`` restricts the types (``area`` only on shapes).

    The ``envmap`` file is checked for existence here; its pixels are read when lights are built.
    """
    if not isinstance(d, dict) or "type" not in d:
        raise SpecError(f"{what}: an emitter is a dict with a 'type' (one of {', '.join(allowed)})")
    kind = d["type"]
    if kind not in allowed:
        raise SpecError(f"{what}.type: {kind!r} is not allowed here; allowed: {', '.join(allowed)}")
    _check_keys(d, _EMITTER_KEYS[kind], what)
    for key in ("radiance", "intensity", "irradiance"):
        if isinstance(d.get(key), dict):
            raise SpecError(f"{what}.{key}: a textured {key} is not supported (a number or [r, g, b]); "
                            "textures drive material colours and roughness")
    out: dict[str, Any] = {}
    if kind in ("area", "constant"):
        out["radiance"] = _color(d.get("radiance", 1.0), f"{what}.radiance")
    elif kind == "spot":
        _spot(d, what, out)
    elif kind == "directional":
        where = f"{what}.direction"
        out["direction"] = _unit(_vector3(d.get("direction", [0.0, 0.0, 1.0]), where), where)
        out["irradiance"] = _color(d.get("irradiance", 1.0), f"{what}.irradiance")
    elif kind == "point":
        if "position" not in d:
            raise SpecError(f"{what}.position: a point light needs a position")
        pos = d["position"]
        if not isinstance(pos, list | tuple) or len(pos) != 3:
            raise SpecError(f"{what}.position: expected [x, y, z], got {pos!r}")
        out["position"] = torch.tensor([_number(v, f"{what}.position") for v in pos], dtype=torch.float64)
        out["intensity"] = _color(d.get("intensity", 1.0), f"{what}.intensity")
    else:
        if "filename" not in d or not isinstance(d["filename"], str):
            raise SpecError(f"{what}.filename: an envmap needs a filename (.exr or .hdr)")
        out["filename"] = d["filename"]
        out["scale"] = _number(d.get("scale", 1.0), f"{what}.scale", 0.0)
        out["to_world"] = d.get("to_world")
    return EmitterSpec(kind, out)
