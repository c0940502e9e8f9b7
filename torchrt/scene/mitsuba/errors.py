"""The importer's error and warning classes, and the formatting of name lists in their messages."""

from __future__ import annotations

from collections.abc import Collection

__all__ = ["MitsubaError", "MitsubaWarning", "names"]


class MitsubaError(ValueError):
    """A Mitsuba XML file this importer cannot translate.

    The message names the file, the line and the element at fault, and what is supported there.

    Attributes:
        filename: the XML file.
        line: the line number of the element at fault (``None`` when not known).
        element: the element at fault, e.g. ``'<bsdf type="measured">'`` (``None`` when not known).
    """

    def __init__(self, message: str, filename: str = "", line: int | None = None, element: str | None = None):
        super().__init__(message)
        self.filename = filename
        self.line = line
        self.element = element


class MitsubaWarning(UserWarning):
    """A Mitsuba XML feature that is dropped (it has no torchrt counterpart) or a dubious value."""


def names(items: Collection[str]) -> str:
    """``items`` sorted and comma separated, or ``none`` when there are none (for "supported: ..." lists).

    Example:
        >>> names({"sphere", "cube"}), names(())
        ('cube, sphere', 'none')
    """
    return ", ".join(sorted(items)) if items else "none"
