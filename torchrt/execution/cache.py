"""A directory of finished units' results, so that a rerun skips the units that finished before."""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from torchrt.keys import digest

__all__ = ["ResultCache", "function_name", "unit_key"]

#: What :meth:`ResultCache.load` returns for a unit that has no stored result.
MISSING = object()


def function_name(fn: Callable[..., Any]) -> str:
    """``module.qualname`` of a function (what the cache keys on, not its code)."""
    return f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', type(fn).__qualname__)}"


def unit_key(item: object) -> str:
    """The stable description of a unit: ``item.key()`` where it has one, else ``repr(item)``."""
    key = getattr(item, "key", None)
    return str(key()) if callable(key) else repr(item)


class ResultCache:
    """Results of ``fn`` per unit, one ``torch.save`` file per unit under ``directory``.

    A file is named by the unit (its ``name`` attribute when it has one) and a digest
    (:func:`torchrt.keys.digest`) of ``function_name(fn)`` and :func:`unit_key` of the unit,
    and holds that key beside the
    result, so a file written for another function or unit is never taken for this one. The key
    does not cover the ``shared`` object of :meth:`Backend.map <torchrt.execution.Backend.map>`
    nor the function's code: use one directory per scene and clear it when the code changes.
    Files are written to a temporary name and renamed, so an interrupted write leaves no file.
    They are pickles: load only directories you wrote.
    """

    def __init__(self, directory: str | os.PathLike[str], fn: Callable[..., Any]) -> None:
        self.directory = Path(directory)
        self.fn_name = function_name(fn)

    def _key(self, item: object) -> str:
        return f"{self.fn_name}\n{unit_key(item)}"

    def path(self, item: object) -> Path:
        """The file of ``item``'s result."""
        name = getattr(item, "name", None)
        prefix = f"{name}_" if isinstance(name, str) and re.fullmatch(r"[\w.-]{1,80}", name) else ""
        return self.directory / f"{prefix}{digest(self._key(item), length=20)}.pt"

    def load(self, item: object) -> Any:
        """The stored result of ``item``, or :data:`MISSING`."""
        import torch

        path = self.path(item)
        if not path.is_file():
            return MISSING
        stored = torch.load(path, map_location="cpu", weights_only=False)
        if not isinstance(stored, dict) or stored.get("key") != self._key(item):
            return MISSING
        return stored["result"]

    def save(self, item: object, result: Any) -> Path:
        """Store ``result`` as ``item``'s (atomically: write, then rename)."""
        import torch

        path = self.path(item)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        torch.save({"key": self._key(item), "result": result}, tmp)
        os.replace(tmp, path)
        return path
