"""``<emitter>`` elements: ``point``, ``constant`` and ``envmap`` at the scene level, ``area`` inside shapes.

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
    ctx.register(node, out)
    return out
