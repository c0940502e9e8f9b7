"""``<sensor type="perspective|thinlens|orthographic">`` with its ``<film>``, ``<rfilter>`` and ``<sampler>``.

The native camera takes a field of view along ``x`` or ``y``. Mitsuba's ``diagonal``, ``smaller`` and
``larger`` axes, and a ``focal_length`` (a 35 mm film equivalent, i.e. a diagonal field of view), are
converted to one of those for the film's resolution, as Mitsuba 3's ``perspective`` sensor does.
The sampler's ``sample_count``, type and ``seed`` go into the render settings.
"""

from __future__ import annotations

import math
from typing import Any

from torchrt.scene.mitsuba.context import Context
from torchrt.scene.mitsuba.errors import names
from torchrt.scene.mitsuba.parse import Node
from torchrt.scene.mitsuba.tables import (
    CAMERA_IGNORED,
    CAMERA_PROPS,
    DEFAULT_FOCAL_LENGTH,
    DEFAULT_FOV_AXIS,
    DEFAULT_RESOLUTION,
    DEFAULT_SAMPLE_COUNT,
    FILM_IGNORED,
    FILM_PROPS,
    FILMS,
    FOV_AXES,
    ORTHOGRAPHIC_PROPS,
    SAMPLER_IGNORED,
    SAMPLER_PROPS,
    SAMPLERS,
    SENSORS,
    THINLENS_PROPS,
)
from torchrt.scene.mitsuba.values import collect, convert_props

__all__ = ["fov_from_focal_length", "fov_on_xy", "rfilter", "sampler", "sensor"]


def sensor(ctx: Context, node: Node) -> dict[str, Any]:
    """The native camera dict of a ``<sensor>`` (its sampler goes into ``ctx.render``)."""
    ctx.check_attrs(node, ("type", "id", "name"))
    kind = ctx.plugin_type(node, SENSORS)
    props, objects = collect(ctx, node, ("film", "sampler"))
    spec = {"thinlens": THINLENS_PROPS, "orthographic": ORTHOGRAPHIC_PROPS}.get(kind, CAMERA_PROPS)
    values = convert_props(ctx, node, props, spec, tuple(n for n in CAMERA_IGNORED if n not in spec))
    width, height = DEFAULT_RESOLUTION
    films = [o for o in objects if o.tag == "film"]
    samplers = [o for o in objects if o.tag == "sampler"]
    extras = films[1:] + samplers[1:]
    if extras:
        raise ctx.error(extras[0], f"a sensor takes at most one <{extras[0].tag}>")
    if films:
        width, height = _film(ctx, films[0], width, height)
    if samplers:
        sampler(ctx, samplers[0])
    if kind == "orthographic":
        ortho: dict[str, Any] = {"type": "orthographic", "resolution": [width, height]}
        if "to_world" in values:
            ortho["to_world"] = values["to_world"]
        if "near_clip" in values:
            ortho["near_clip"] = values["near_clip"]
        return ortho  # far_clip: rays are not cut off (Mitsuba's default 1e4 bounds no scene here)
    fov_axis = values.get("fov_axis", DEFAULT_FOV_AXIS)
    if fov_axis not in FOV_AXES:
        raise ctx.error(props["fov_axis"].node, f"unsupported fov_axis '{fov_axis}'; supported: {names(FOV_AXES)}")
    if "fov" in values and "focal_length" in values:
        raise ctx.error(node, "give either fov or focal_length, not both")
    if "fov" in values:
        fov = values["fov"]
        if not 0 < fov < 180:
            raise ctx.error(props["fov"].node, f"fov {fov} must lie in (0, 180) degrees")
    else:
        where = props["focal_length"].node if "focal_length" in props else node
        fov = fov_from_focal_length(ctx, where, values.get("focal_length", DEFAULT_FOCAL_LENGTH))
        fov_axis = "diagonal"  # Mitsuba ignores fov_axis with a focal length
    fov, fov_axis = fov_on_xy(fov, fov_axis, width, height)
    camera: dict[str, Any] = {
        "type": "perspective",
        "fov": fov,
        "fov_axis": fov_axis,
        "resolution": [width, height],
    }
    if "to_world" in values:
        camera["to_world"] = values["to_world"]
    if kind == "thinlens":
        if "aperture_radius" in values:
            camera["lens_radius"] = values["aperture_radius"]
        if "focus_distance" in values:
            camera["focus_distance"] = values["focus_distance"]
    return camera


def _film(ctx: Context, film: Node, width: int, height: int) -> tuple[int, int]:
    """The resolution of an ``hdrfilm`` (``width`` and ``height`` when it does not give them)."""
    ctx.check_attrs(film, ("type", "id", "name"))
    ctx.plugin_type(film, FILMS)
    fprops, filters = collect(ctx, film, ("rfilter",))
    for f in filters:
        rfilter(ctx, f)
    fvalues = convert_props(ctx, film, fprops, FILM_PROPS, FILM_IGNORED)
    width, height = fvalues.get("width", width), fvalues.get("height", height)
    if width < 1 or height < 1:
        raise ctx.error(film, f"the resolution {width} x {height} must be positive")
    return width, height


def fov_from_focal_length(ctx: Context, node: Node, value: Any) -> float:
    """Mitsuba's ``focal_length`` (35 mm film equivalent, e.g. ``"50mm"``) as a diagonal field of view in degrees.

    The field of view is that of a 36 x 24 mm film's diagonal behind a lens of that focal length; ``node``
    is the element named in an error.
    """
    text = str(value).strip()
    if text.endswith("mm"):
        text = text[:-2]
    try:
        f = float(text)
    except ValueError:
        raise ctx.error(node, f"focal_length '{value}' is not a length in mm") from None
    if f <= 0:
        raise ctx.error(node, "focal_length must be > 0")
    return math.degrees(2.0 * math.atan(math.hypot(36.0, 24.0) / (2.0 * f)))


def fov_on_xy(fov: float, axis: str, width: int, height: int) -> tuple[float, str]:
    """Rewrites ``diagonal``/``smaller``/``larger`` fields of view as ``x`` or ``y`` ones (as Mitsuba does).

    Example:
        >>> fov_on_xy(50.0, "smaller", 400, 300)
        (50.0, 'y')
    """
    if axis == "smaller":
        return fov, "y" if width > height else "x"
    if axis == "larger":
        return fov, "x" if width > height else "y"
    if axis == "diagonal":
        t = math.tan(math.radians(fov) / 2.0) * width / math.hypot(width, height)
        return math.degrees(2.0 * math.atan(t)), "x"
    return fov, axis


def rfilter(ctx: Context, node: Node) -> None:
    """A film's reconstruction filter: ``box`` is torchrt's own (silent); others warn and are dropped."""
    ctx.check_attrs(node, ("type", "id", "name"))
    if node.attrs.get("type") != "box":
        ctx.warn(node, "reconstruction filters are ignored by torchrt (it uses box filtering)")
        return
    if node.children:
        raise ctx.error(node, "the box filter takes no properties (its radius is half a pixel)")


def sampler(ctx: Context, node: Node) -> None:
    """A ``<sampler>``: its type, ``sample_count`` (as ``spp``) and ``seed`` go into ``ctx.render``."""
    ctx.check_attrs(node, ("type", "id", "name"))
    kind = ctx.plugin_type(node, SAMPLERS)
    props, _ = collect(ctx, node)
    values = convert_props(ctx, node, props, SAMPLER_PROPS, SAMPLER_IGNORED)
    spp = values.get("sample_count", DEFAULT_SAMPLE_COUNT)
    if spp < 1:
        raise ctx.error(props["sample_count"].node, f"sample_count {spp} must be >= 1")
    ctx.render["spp"] = spp
    ctx.render["sampler"] = kind
    if "seed" in values:
        ctx.render["seed"] = values["seed"]
    ctx.sampler_seen = True
