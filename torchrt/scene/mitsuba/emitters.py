"""``<emitter>`` elements: ``point``, ``spot``, ``directional``, ``constant``, ``envmap``; ``area`` in shapes.

A point emitter's ``to_world`` becomes its ``position``: the image of the origin under the transform,
evaluated by ``torchrt/scene/transforms.py`` (Mitsuba places a point light at ``to_world``'s origin).
"""

from __future__ import annotations

from typing import Any

from torchrt.scene.mitsuba.context import Context
from torchrt.scene.mitsuba.parse import Node
from torchrt.scene.mitsuba.tables import EMITTER_IGNORED, EMITTER_PROPS
from torchrt.scene.mitsuba.values import collect, convert_props
from torchrt.scene.transforms import TransformError, parse_transform, transform_point

__all__ = ["emitter"]


def _oriented(ctx: Context, node: Node, props: dict[str, Any], out: dict[str, Any]) -> None:
    """A spot's position and axis, or a directional light's direction, from ``to_world``.

    Mitsuba 3 places both in their local frame pointing along +z (a spot at the origin), so the
    axis is the image of +z under ``to_world`` and the position that of the origin; a
    directional light's explicit ``direction`` wins over its ``to_world``.
    """
    m = None
    if "to_world" in out:
        try:
            m = parse_transform(out.pop("to_world"))
        except TransformError as exc:
            raise ctx.error(props["to_world"].node, str(exc)) from None
    origin = transform_point(m, [0.0, 0.0, 0.0]) if m is not None else [0.0, 0.0, 0.0]
    tip = transform_point(m, [0.0, 0.0, 1.0]) if m is not None else [0.0, 0.0, 1.0]
    axis = [b - a for a, b in zip(origin, tip, strict=True)]
    if out["type"] == "spot":
        out["position"], out["direction"] = list(origin), axis
    elif "direction" not in out:
        out["direction"] = axis


def emitter(ctx: Context, node: Node, allowed: tuple[str, ...]) -> dict[str, Any]:
    """The native emitter dict of an ``<emitter>`` whose type must be one of ``allowed``."""
    ctx.check_attrs(node, ("type", "id", "name"))
    kind = ctx.plugin_type(node, allowed)
    props, _ = collect(ctx, node)
    out: dict[str, Any] = {"type": kind}
    out.update(convert_props(ctx, node, props, EMITTER_PROPS[kind], EMITTER_IGNORED))
    if kind == "area" and "radiance" not in out:
        raise ctx.error(node, 'an area emitter needs a radiance (<rgb name="radiance" value="..."/>)')
    if kind == "point":
        if "position" in out and "to_world" in out:
            raise ctx.error(node, "give either position or to_world, not both")
        if "to_world" in out:
            try:
                out["position"] = transform_point(parse_transform(out.pop("to_world")), [0.0, 0.0, 0.0])
            except TransformError as exc:
                raise ctx.error(props["to_world"].node, str(exc)) from None
        out.setdefault("position", [0.0, 0.0, 0.0])
    if kind in ("spot", "directional"):
        _oriented(ctx, node, props, out)
    ctx.register(node, out)
    return out
