"""Reading a Mitsuba XML file into a small element tree with line numbers.

The file is parsed with the standard library's expat, so that every element keeps the line it starts
on for error messages. ``$name`` and ``${name}`` in any attribute are replaced, in document order, by
the value of an earlier ``<default name="name" value="..."/>`` or of a keyword argument of
``mitsuba_to_dict`` (which wins, like ``mitsuba.load_file(path, spp=64)``).
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from typing import Any
from xml.parsers import expat

from torchrt.scene.mitsuba.errors import MitsubaError, MitsubaWarning, names
from torchrt.scene.mitsuba.tables import PARAM

__all__ = ["Node", "Parser", "default_str"]


@dataclass
class Node:
    """An XML element: its tag, attributes (parameters substituted), start line and child elements."""

    tag: str
    attrs: dict[str, str]
    line: int
    children: list[Node] = field(default_factory=list)

    def describe(self) -> str:
        """The element as messages show it: its tag with its ``type``, ``name`` and ``id`` attributes.

        Example:
            >>> Node("bsdf", {"id": "m", "type": "measured"}, 3).describe()
            '<bsdf type="measured" id="m">'
        """
        shown = "".join(f' {k}="{self.attrs[k]}"' for k in ("type", "name", "id") if k in self.attrs)
        return f"<{self.tag}{shown}>"


def default_str(value: Any) -> str:
    """A keyword argument of ``mitsuba_to_dict`` written the way Mitsuba reads parameter values.

    Example:
        >>> default_str(True), default_str((0.1, 0.2, 0.3)), default_str(64)
        ('true', '0.1, 0.2, 0.3', '64')
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (tuple, list)):
        return ", ".join(default_str(v) for v in value)
    return str(value)


class Parser:
    """Builds a :class:`Node` tree with expat, substituting ``$name`` parameters in document order.

    Args:
        path: the file's name, for messages.
        overrides: parameter values that win over the file's ``<default>`` elements.
    """

    def __init__(self, path: str, overrides: dict[str, str]):
        self.path = path
        self.overrides = overrides
        self.params: dict[str, str] = dict(overrides)
        self.used: set[str] = set()
        self.stack: list[Node] = []
        self.root: Node | None = None
        self.parser = expat.ParserCreate()
        self.parser.StartElementHandler = self._start
        self.parser.EndElementHandler = self._end

    def _fail(self, line: int, element: str, message: str) -> MitsubaError:
        return MitsubaError(f"{self.path}, line {line}: {element}: {message}", self.path, line, element)

    def _substitute(self, tag: str, line: int, value: str) -> str:
        def repl(match: re.Match[str]) -> str:
            name = match.group(1) or match.group(2)
            if name not in self.params:
                raise self._fail(
                    line,
                    f"<{tag}>",
                    f'undefined parameter ${name}: declare it with <default name="{name}" value="..."/> '
                    f"before its use or pass {name}=... to mitsuba_to_dict (defined: {names(self.params)})",
                )
            self.used.add(name)
            return self.params[name]

        return PARAM.sub(repl, value)

    def _start(self, tag: str, attrs: dict[str, str]) -> None:
        line = self.parser.CurrentLineNumber
        attrs = {k: self._substitute(tag, line, v) if "$" in v else v for k, v in attrs.items()}
        node = Node(tag, attrs, line)
        if tag == "default":
            name, value = attrs.get("name"), attrs.get("value")
            if name is None or value is None or set(attrs) - {"name", "value"}:
                raise self._fail(line, node.describe(), 'a default takes exactly name="..." and value="..."')
            if name not in self.overrides:
                self.params[name] = value
        if self.stack:
            self.stack[-1].children.append(node)
        else:
            self.root = node
        self.stack.append(node)

    def _end(self, tag: str) -> None:
        self.stack.pop()

    def parse(self, data: bytes) -> Node:
        """The root element of the XML document ``data``.

        Warns (``MitsubaWarning``, attributed to the caller of ``mitsuba_to_dict``) about overrides the
        file never uses.

        Raises:
            MitsubaError: the XML is malformed, a ``<default>`` is malformed, or a parameter is used
                before it is defined.
        """
        try:
            self.parser.Parse(data, True)
        except expat.ExpatError as e:
            message = expat.errors.messages[e.code] if e.code is not None else str(e)
            raise MitsubaError(
                f"{self.path}, line {e.lineno}: malformed XML: {message} (column {e.offset})", self.path, e.lineno
            ) from None
        assert self.root is not None  # expat rejects a document without a root element
        unused = set(self.overrides) - self.used
        if unused:
            warnings.warn(
                f"{self.path}: parameters passed to mitsuba_to_dict but never used: {names(unused)}",
                MitsubaWarning,
                stacklevel=3,
            )
        return self.root
