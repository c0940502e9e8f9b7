"""``<shape>`` elements: ``obj``, ``ply``, ``rectangle``, ``cube``, ``sphere`` and ``disk``, as native shape dicts.

A shape's nested ``<bsdf>`` stays inline unless it has an id (then it goes into ``materials``); a ``<ref>``
names a material; a nested ``<emitter type="area">`` makes the shape a light.
"""

from __future__ import annotations

import copy
from typing import Any

from torchrt.scene.mitsuba.bsdfs import bsdf
from torchrt.scene.mitsuba.context import Context
from torchrt.scene.mitsuba.emitters import emitter
from torchrt.scene.mitsuba.parse import Node
from torchrt.scene.mitsuba.tables import SHAPE_DEFAULTS, SHAPE_IGNORED, SHAPE_PROPS, SHAPES
from torchrt.scene.mitsuba.values import collect, convert_props

__all__ = ["shape"]


def shape(ctx: Context, node: Node) -> dict[str, Any]:
    """The native shape dict of a ``<shape>`` (materials it defines with an id go into ``ctx.materials``)."""
    ctx.check_attrs(node, ("type", "id", "name"))
    kind = ctx.plugin_type(node, SHAPES)
    props, objects = collect(ctx, node, ("bsdf", "ref", "emitter"))
    out: dict[str, Any] = {"type": kind}
    out.update(copy.deepcopy(SHAPE_DEFAULTS.get(kind, {})))
    out.update(convert_props(ctx, node, props, SHAPE_PROPS[kind], SHAPE_IGNORED))
    if out.pop("flip_normals", False):
        raise ctx.error(props["flip_normals"].node, "flip_normals=true is not supported")
    if kind in ("obj", "ply") and "filename" not in out:
        raise ctx.error(node, f'a {kind} shape needs a filename (<string name="filename" value="..."/>)')
    if kind == "sphere" and out["radius"] <= 0:
        raise ctx.error(props["radius"].node, "the radius must be > 0")
    material_node: Node | None = None
    for obj in objects:
        if obj.tag == "emitter":
            if "emitter" in out:
                raise ctx.error(obj, "a shape takes at most one emitter")
            out["emitter"] = emitter(ctx, obj, ("area",))
            continue
        if material_node is not None:
            raise ctx.error(obj, f"a shape takes at most one bsdf (the first is on line {material_node.line})")
        material_node = obj
        if obj.tag == "ref":
            ident, value = ctx.ref(obj)
            ctx.materials.setdefault(ident, value)
            out["material"] = ident
        else:
            value = bsdf(ctx, obj)
            if "id" in obj.attrs:
                ctx.materials[obj.attrs["id"]] = value
                out["material"] = obj.attrs["id"]
            else:
                out["material"] = value
    if "id" in node.attrs:
        out["name"] = node.attrs["id"]
    ctx.register(node, out)
    return out
