"""``<integrator type="path|volpath|direct">``: the native ``render`` settings of the scene.

They are ``integrator``, ``max_depth``, ``rr_depth`` and ``hide_emitters`` (Mitsuba's defaults for
the last two, 5 and false, are torchrt's too).

``volpath`` renders as ``path`` (torchrt has no participating media); Mitsuba's ``path`` has an unbounded
``max_depth`` (-1) unless the file gives one.
"""

from __future__ import annotations

from torchrt.scene.mitsuba.context import Context
from torchrt.scene.mitsuba.parse import Node
from torchrt.scene.mitsuba.tables import DEFAULT_MAX_DEPTH, INTEGRATOR_IGNORED, INTEGRATOR_PROPS, INTEGRATORS
from torchrt.scene.mitsuba.values import collect, convert_props

__all__ = ["integrator"]


def integrator(ctx: Context, node: Node) -> None:
    """The scene's one ``<integrator>``: its settings go into ``ctx.render``."""
    if ctx.integrator_node is not None:
        raise ctx.error(node, f"a scene takes one integrator (the first is on line {ctx.integrator_node.line})")
    ctx.integrator_node = node
    ctx.check_attrs(node, ("type", "id", "name"))
    kind = ctx.plugin_type(node, INTEGRATORS)
    props, _ = collect(ctx, node)
    values = convert_props(ctx, node, props, INTEGRATOR_PROPS, INTEGRATOR_IGNORED)
    ctx.render["integrator"] = INTEGRATORS[kind]
    if "max_depth" in values:
        depth = values["max_depth"]
        if depth < -1 or depth == 0:
            raise ctx.error(props["max_depth"].node, f"max_depth {depth} must be >= 1 or -1 (unbounded)")
        ctx.render["max_depth"] = depth
    elif kind != "direct":
        ctx.render["max_depth"] = DEFAULT_MAX_DEPTH
    if "rr_depth" in values:
        if values["rr_depth"] < 1:
            raise ctx.error(props["rr_depth"].node, f"rr_depth {values['rr_depth']} must be >= 1")
        ctx.render["rr_depth"] = values["rr_depth"]
    if "hide_emitters" in values:
        ctx.render["hide_emitters"] = values["hide_emitters"]
