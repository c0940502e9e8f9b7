"""The state of one conversion: the file, the scene dict being built, the ids seen, and messages."""

from __future__ import annotations

import warnings
from collections.abc import Collection
from pathlib import Path
from typing import Any

from torchrt.scene.mitsuba.errors import MitsubaError, MitsubaWarning, names
from torchrt.scene.mitsuba.parse import Node

__all__ = ["Context"]


class Context:
    """What the converters of one file share.

    Args:
        path: the XML file (absolute); relative ``filename`` values are resolved against its folder.

    Attributes:
        camera: the native ``camera`` dict, once the first ``<sensor>`` is converted.
        render: the native ``render`` settings given by the file (Mitsuba's defaults are added last).
        materials: the native ``materials`` table: top-level BSDFs and those referenced by id.
        shapes: the native ``shapes`` list.
        emitters: the native top-level ``emitters`` list.
        ids: id -> (tag, element, converted value) of the objects converted so far.
        all_ids: every id in the file, converted or not (generated material names avoid them).
        integrator_node: the ``<integrator>`` element, once seen.
        sampler_seen: whether a ``<sampler>`` was converted.
    """

    def __init__(self, path: Path):
        self.path = path
        self.name = str(path)
        self.folder = path.parent
        self.camera: dict[str, Any] | None = None
        self.render: dict[str, Any] = {}
        self.materials: dict[str, Any] = {}
        self.shapes: list[dict[str, Any]] = []
        self.emitters: list[dict[str, Any]] = []
        self.ids: dict[str, tuple[str, Node, Any]] = {}
        self.all_ids: set[str] = set()
        self.integrator_node: Node | None = None
        self.sampler_seen = False

    # -- messages ------------------------------------------------------------------------
    def error(self, node: Node, message: str) -> MitsubaError:
        """A ``MitsubaError`` naming the file, the line and the element ``node``."""
        element = node.describe()
        return MitsubaError(f"{self.name}, line {node.line}: {element}: {message}", self.name, node.line, element)

    def warn(self, node: Node, message: str) -> None:
        """Issues a ``MitsubaWarning`` naming the file, the line and the element ``node``."""
        warnings.warn(f"{self.name}, line {node.line}: {node.describe()}: {message}", MitsubaWarning, stacklevel=4)

    # -- attributes ----------------------------------------------------------------------
    def check_attrs(self, node: Node, allowed: tuple[str, ...]) -> None:
        """Rejects attributes of ``node`` outside ``allowed``."""
        extra = set(node.attrs) - set(allowed)
        if extra:
            raise self.error(node, f"unsupported attribute(s) {names(extra)}; supported: {names(allowed)}")

    def attr(self, node: Node, name: str) -> str:
        """The attribute ``name`` of ``node``, which must be there."""
        if name not in node.attrs:
            raise self.error(node, f'missing attribute "{name}"')
        return node.attrs[name]

    def plugin_type(self, node: Node, supported: Collection[str]) -> str:
        """The ``type`` attribute of a plugin element, which must be one of ``supported``."""
        kind = self.attr(node, "type")
        if kind not in supported:
            raise self.error(node, f"unsupported {node.tag} type '{kind}'; supported: {names(supported)}")
        return kind

    # -- ids -----------------------------------------------------------------------------
    def register(self, node: Node, value: Any) -> None:
        """Records the converted ``value`` of ``node`` under its ``id`` (if it has one) for later ``<ref>``."""
        ident = node.attrs.get("id")
        if ident is None:
            return
        if ident in self.ids:
            raise self.error(node, f"duplicate id '{ident}' (first on line {self.ids[ident][1].line})")
        self.ids[ident] = (node.tag, node, value)

    def ref(self, node: Node, tags: tuple[str, ...] = ("bsdf",)) -> tuple[str, dict[str, Any]]:
        """A ``<ref id=".."/>`` to an object defined earlier (one of ``tags``): its id and its dict."""
        self.check_attrs(node, ("id", "name"))
        if node.children:
            raise self.error(node, "a ref takes no nested elements")
        ident = self.attr(node, "id")
        if ident not in self.ids:
            raise self.error(
                node, f"reference to unknown id '{ident}' (define it before its use); known ids: {names(self.ids)}"
            )
        tag, _, value = self.ids[ident]
        if tag not in tags:
            wanted = " or ".join(f"<{t}>" for t in tags)
            raise self.error(node, f"id '{ident}' is a <{tag}>; a reference here must name a {wanted}")
        return ident, value
