"""Property values, read from their elements and checked against a plugin's spec.

The property elements are ``float``, ``integer``, ``boolean``, ``string``, ``rgb``, ``spectrum``,
``point``, ``vector`` and ``transform``.

Transforms stay the list of operations in document order (``[A, B]`` means ``B @ A``), as the native
format reads them (``torchrt/scene/transforms.py``); a ``lookat`` without ``up`` gets Mitsuba's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from torchrt.scene.mitsuba.context import Context
from torchrt.scene.mitsuba.errors import names
from torchrt.scene.mitsuba.parse import Node
from torchrt.scene.mitsuba.tables import (
    IOR_KEPT_AS_NAMES,
    MITSUBA_IOR,
    NUMBER_SPLIT,
    PROPERTY_TAGS,
    TRANSFORM_OPS,
    Spec,
)
from torchrt.scene.transforms import TransformError, lookat_up

__all__ = ["Prop", "collect", "convert_prop", "convert_props", "numbers", "prop_value", "transform", "vector"]

#: Per kind of a spec: the property elements that may give it.
_ACCEPTED: dict[str, tuple[str, ...]] = {
    "float": ("float", "integer"),
    "int": ("integer", "float"),
    "bool": ("boolean",),
    "str": ("string",),
    "str|float": ("string", "float", "integer"),
    "filename": ("string",),
    "color": ("rgb", "spectrum", "float", "integer"),
    "point": ("point", "vector"),
    "transform": ("transform",),
    "ior": ("float", "integer", "string"),
}


@dataclass
class Prop:
    """A named property of a plugin: its element, the element's tag (float, integer, rgb, ...) and its value."""

    node: Node
    kind: str
    value: Any


def numbers(ctx: Context, node: Node, text: str, counts: tuple[int, ...], what: str = "value") -> list[float]:
    """The finite numbers of the attribute ``what`` (``text``), of one of the lengths ``counts``."""
    parts = [p for p in NUMBER_SPLIT.split(text.strip()) if p]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ctx.error(node, f'{what}="{text}" is not a list of numbers') from None
    if len(values) not in counts:
        expected = " or ".join(str(c) for c in counts)
        raise ctx.error(node, f'{what}="{text}" has {len(values)} numbers, expected {expected}')
    if not all(math.isfinite(v) for v in values):
        raise ctx.error(node, f'{what}="{text}" is not finite')
    return values


def vector(ctx: Context, node: Node, default: float) -> list[float]:
    """A 3-vector from ``value="x, y, z"`` (or one number for all three) or from ``x=``, ``y=``, ``z=``."""
    if "value" in node.attrs:
        if any(k in node.attrs for k in "xyz"):
            raise ctx.error(node, 'give either value="..." or x/y/z attributes, not both')
        v = numbers(ctx, node, node.attrs["value"], (1, 3))
        return v * 3 if len(v) == 1 else v
    return [numbers(ctx, node, node.attrs[k], (1,), k)[0] if k in node.attrs else default for k in ("x", "y", "z")]


def prop_value(ctx: Context, node: Node) -> Any:  # noqa: PLR0911 (one return per property tag)
    """The value of a property element (its tag is one of ``PROPERTY_TAGS``)."""
    tag = node.tag
    if tag == "transform":
        ctx.check_attrs(node, ("name",))
        return transform(ctx, node)
    if node.children:
        raise ctx.error(node, "a property element takes no nested elements")
    if tag in ("point", "vector"):
        ctx.check_attrs(node, ("name", "value", "x", "y", "z"))
        return vector(ctx, node, 0.0)
    if tag == "spectrum":
        ctx.check_attrs(node, ("name", "value", "filename"))
        text = node.attrs.get("value")
        if text is None or ":" in text or len([p for p in NUMBER_SPLIT.split(text.strip()) if p]) != 1:
            raise ctx.error(
                node,
                'only scalar spectra supported (value="0.5"); use <rgb> for colours, not wavelength:value pairs',
            )
        return numbers(ctx, node, text, (1,))[0]
    ctx.check_attrs(node, ("name", "value"))
    text = ctx.attr(node, "value")
    if tag == "rgb":
        v = numbers(ctx, node, text, (1, 3))
        return v * 3 if len(v) == 1 else v
    if tag == "float":
        return numbers(ctx, node, text, (1,))[0]
    if tag == "integer":
        try:
            return int(text.strip())
        except ValueError:
            raise ctx.error(node, f'value="{text}" is not an integer') from None
    if tag == "boolean":
        low = text.strip().lower()
        if low not in ("true", "false"):
            raise ctx.error(node, f'value="{text}" is not a boolean; use true or false')
        return low == "true"
    return text  # string


def _rotate(ctx: Context, op: Node) -> dict[str, Any]:
    ctx.check_attrs(op, ("angle", "value", "axis", "x", "y", "z"))
    angle = numbers(ctx, op, ctx.attr(op, "angle"), (1,), "angle")[0]
    if "axis" in op.attrs:
        if "value" in op.attrs or any(k in op.attrs for k in "xyz"):
            raise ctx.error(op, 'give the axis once: axis="...", value="..." or x/y/z')
        axis = numbers(ctx, op, op.attrs["axis"], (3,), "axis")
    elif "value" in op.attrs and not any(k in op.attrs for k in "xyz"):
        axis = numbers(ctx, op, op.attrs["value"], (3,))
    else:
        axis = vector(ctx, op, 0.0)
    if not any(axis):
        raise ctx.error(op, "the rotation axis is zero")
    return {"axis": axis, "angle": angle}


def _lookat(ctx: Context, op: Node) -> dict[str, Any]:
    ctx.check_attrs(op, ("origin", "target", "up"))
    origin = numbers(ctx, op, ctx.attr(op, "origin"), (3,), "origin")
    target = numbers(ctx, op, ctx.attr(op, "target"), (3,), "target")
    try:
        up = lookat_up(origin, target)  # Mitsuba's default; checks origin != target before "up" is read
        if "up" in op.attrs:
            up = lookat_up(origin, target, numbers(ctx, op, op.attrs["up"], (3,), "up"))
    except TransformError as exc:
        raise ctx.error(op, str(exc)) from None
    return {"origin": origin, "target": target, "up": up}


def transform(ctx: Context, node: Node) -> list[dict[str, Any]]:
    """A ``<transform>``: its operations in document order, as the native format's list of operations."""
    ops: list[dict[str, Any]] = []
    for op in node.children:
        if op.children:
            raise ctx.error(op, "a transform operation takes no nested elements")
        if op.tag == "translate":
            ctx.check_attrs(op, ("value", "x", "y", "z"))
            ops.append({"translate": vector(ctx, op, 0.0)})
        elif op.tag == "scale":
            ctx.check_attrs(op, ("value", "x", "y", "z"))
            if "value" in op.attrs and not any(k in op.attrs for k in "xyz"):
                v = numbers(ctx, op, op.attrs["value"], (1, 3))
                ops.append({"scale": v[0] if len(v) == 1 else v})
            else:
                ops.append({"scale": vector(ctx, op, 1.0)})
        elif op.tag == "rotate":
            ops.append({"rotate": _rotate(ctx, op)})
        elif op.tag == "matrix":
            ctx.check_attrs(op, ("value",))
            m = numbers(ctx, op, ctx.attr(op, "value"), (16, 9))
            if len(m) == 9:
                rows = [[*m[0:3], 0.0], [*m[3:6], 0.0], [*m[6:9], 0.0], [0.0, 0.0, 0.0, 1.0]]
            else:
                rows = [m[0:4], m[4:8], m[8:12], m[12:16]]
            ops.append({"matrix": rows})
        elif op.tag == "lookat":
            ops.append({"lookat": _lookat(ctx, op)})
        else:
            raise ctx.error(op, f"unsupported transform operation; supported: {names(TRANSFORM_OPS)}")
    return ops


def collect(ctx: Context, node: Node, nested: tuple[str, ...] = ()) -> tuple[dict[str, Prop], list[Node]]:
    """Splits a plugin's children into named properties and nested objects (``nested`` tags)."""
    props: dict[str, Prop] = {}
    objects: list[Node] = []
    for child in node.children:
        if child.tag in PROPERTY_TAGS:
            name = ctx.attr(child, "name")
            if name in props:
                raise ctx.error(child, f"property '{name}' given twice (first on line {props[name].node.line})")
            props[name] = Prop(child, child.tag, prop_value(ctx, child))
        elif child.tag in nested:
            objects.append(child)
        elif child.tag == "default":
            continue
        else:
            raise ctx.error(
                child,
                f"unsupported element inside {node.describe()}; supported: {names(PROPERTY_TAGS + nested)}",
            )
    return props, objects


def convert_props(
    ctx: Context, node: Node, props: dict[str, Prop], spec: Spec, ignored: tuple[str, ...] = ()
) -> dict[str, Any]:
    """Checks the properties against ``spec`` (name -> kind) and converts their values.

    The properties named in ``ignored`` are dropped with a warning.
    """
    out: dict[str, Any] = {}
    for name, prop in props.items():
        if name in ignored:
            ctx.warn(prop.node, f"property '{name}' of {node.describe()} is ignored by torchrt")
            continue
        if name not in spec:
            raise ctx.error(
                prop.node,
                f"unsupported property '{name}' of {node.describe()}; supported: {names(spec)}"
                + (f" (ignored with a warning: {names(ignored)})" if ignored else ""),
            )
        out[name] = convert_prop(ctx, prop, spec[name])
    return out


def convert_prop(ctx: Context, prop: Prop, kind: str) -> Any:  # noqa: PLR0911 (one return per kind)
    """The native value of ``prop`` for a spec's ``kind``, checking that its element may give that kind.

    ``filename`` values become absolute paths (resolved against the XML file's folder); an ``ior`` given
    by name becomes its number, except the names in ``IOR_KEPT_AS_NAMES``.
    """
    tag, value, node = prop.kind, prop.value, prop.node
    accepted = _ACCEPTED[kind]
    if tag not in accepted:
        forms = " or ".join(f"<{a}>" for a in accepted)
        raise ctx.error(node, f"property '{node.attrs['name']}' must be given as {forms}, not <{tag}>")
    if kind == "int":
        if tag == "float" and not float(value).is_integer():
            raise ctx.error(node, f"property '{node.attrs['name']}' must be an integer")
        return int(value)
    if kind in ("float", "color") and tag in ("float", "integer"):
        return float(value)
    if kind == "filename":
        return str((ctx.folder / value).resolve())
    if kind == "ior":
        if tag == "string":
            name = value.strip().lower()
            if name in IOR_KEPT_AS_NAMES:
                return name
            if name not in MITSUBA_IOR:
                raise ctx.error(node, f"unknown index of refraction '{value}'; supported: {names(MITSUBA_IOR)}")
            return MITSUBA_IOR[name]
        return float(value)
    return value
