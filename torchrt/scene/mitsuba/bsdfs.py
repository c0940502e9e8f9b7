"""``<bsdf>`` elements as native material dicts.

The types are ``diffuse``, ``twosided``, ``conductor``, ``roughconductor``, ``dielectric``,
``roughdielectric``, ``plastic`` and ``roughplastic``.

Mitsuba 3's defaults are written out (``tables.BSDF_DEFAULTS``): rough BSDFs use the ``beckmann``
distribution with ``alpha`` 0.1, where the native format's default is ``ggx``.
"""

from __future__ import annotations

import copy
from typing import Any

from torchrt.scene.mitsuba.context import Context
from torchrt.scene.mitsuba.errors import names
from torchrt.scene.mitsuba.parse import Node
from torchrt.scene.mitsuba.tables import (
    BSDF_DEFAULTS,
    BSDF_IGNORED,
    BSDF_PROPS,
    BSDF_TEXTURED,
    BSDFS,
    TEXTURE_PROPS,
    TEXTURES,
)  # fmt: skip
from torchrt.scene.mitsuba.values import collect, convert_props
from torchrt.scene.transforms import TransformError, parse_transform

__all__ = ["bsdf", "material_name"]


def bsdf(ctx: Context, node: Node) -> dict[str, Any]:
    """The native material dict of a ``<bsdf>`` (registered under its id, if it has one)."""
    ctx.check_attrs(node, ("type", "id", "name"))
    kind = ctx.plugin_type(node, BSDFS)
    textured = BSDF_TEXTURED.get(kind, ())
    nested = ("bsdf", "ref") if kind == "twosided" else (("texture", "ref") if textured else ())
    props, objects = collect(ctx, node, nested)
    out: dict[str, Any] = {"type": kind}
    out.update(copy.deepcopy(BSDF_DEFAULTS.get(kind, {})))
    out.update(convert_props(ctx, node, props, BSDF_PROPS[kind], BSDF_IGNORED.get(kind, ())))
    if kind != "twosided":
        for tex in objects:
            name = ctx.attr(tex, "name")
            if name not in textured:
                raise ctx.error(
                    tex, f"a texture on '{name}' of a {kind} bsdf is not supported; supported: {names(textured)}"
                )
            if name in props:
                raise ctx.error(tex, f"'{name}' is given twice (a value and a texture)")
            out[name] = copy.deepcopy(ctx.ref(tex, ("texture",))[1]) if tex.tag == "ref" else texture(ctx, tex)
    if kind == "twosided":
        if len(objects) != 1:
            raise ctx.error(
                node,
                f"a twosided bsdf needs exactly one nested <bsdf> or <ref> (got {len(objects)}); "
                "different front and back materials are not supported",
            )
        inner = objects[0]
        out["bsdf"] = copy.deepcopy(ctx.ref(inner)[1]) if inner.tag == "ref" else bsdf(ctx, inner)
    elif kind in ("conductor", "roughconductor"):
        if "material" in out and ("eta" in out or "k" in out):
            raise ctx.error(node, "give either material or eta and k, not both")
        if "material" not in out and "eta" not in out and "k" not in out:
            out["material"] = "none"
    if out.pop("nonlinear", False):
        message = "nonlinear=true is not supported (torchrt's plastic is the linear model, Mitsuba's default)"
        raise ctx.error(props["nonlinear"].node, message)
    if isinstance(out.get("alpha"), int | float) and out["alpha"] < 0:
        raise ctx.error(props["alpha"].node, "alpha must be >= 0")
    ctx.register(node, out)
    return out


def texture(ctx: Context, node: Node) -> dict[str, Any]:
    """The native texture dict of a nested ``<texture type="checkerboard|bitmap">``.

    ``to_uv`` keeps the upper-left 3x3 of the 4x4 transform, as Mitsuba 3 does.
    """
    ctx.check_attrs(node, ("type", "id", "name"))
    kind = ctx.plugin_type(node, TEXTURES)
    props, _ = collect(ctx, node)
    values = convert_props(ctx, node, props, TEXTURE_PROPS[kind])
    out: dict[str, Any] = {"type": kind}
    for key, value in values.items():
        if key != "to_uv":
            out[key] = value
    if "to_uv" in values:
        try:
            m = parse_transform(values["to_uv"])
        except TransformError as exc:
            raise ctx.error(props["to_uv"].node, str(exc)) from None
        out["to_uv"] = m[:3, :3].tolist()
    ctx.register(node, out)
    return out


def material_name(ctx: Context, node: Node) -> str:
    """The name under which a top-level ``<bsdf>`` goes into ``materials``: its id, or a fresh ``bsdf_<k>``."""
    ident = node.attrs.get("id")
    if ident is not None:
        return ident
    k = len(ctx.materials)
    while f"bsdf_{k}" in ctx.all_ids or f"bsdf_{k}" in ctx.materials:
        k += 1
    return f"bsdf_{k}"
