"""One way to name a computation: canonical descriptions and their digests.

Everything that is cached or resumed is keyed through here: a render's checkpoint
(:meth:`torchrt.rendering.RenderSettings.key`), the study's reference images, the references of a
sequence, and the units of the execution layer. :func:`describe` writes the parts as canonical
JSON (sorted keys; tuples as lists; tensors as nested lists; anything else by ``repr``), so the
same inputs always give the same text, and :func:`digest` hashes it with SHA-256.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import Any

__all__ = ["describe", "digest", "file_digest"]


def _plain(value: Any) -> Any:
    """``value`` as JSON-ready data: containers recursively, tensors as lists, others by ``repr``."""
    out: Any = repr(value)
    if isinstance(value, str | int | float | bool) or value is None:
        out = value
    elif isinstance(value, dict):
        out = {str(k): _plain(v) for k, v in value.items()}
    elif isinstance(value, list | tuple):
        out = [_plain(v) for v in value]
    elif isinstance(value, Path):
        out = str(value)
    elif hasattr(value, "tolist") and callable(value.tolist):  # tensors and arrays
        out = _plain(value.tolist())
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        out = {"type": type(value).__name__, **fields}
    return out


def describe(*parts: Any) -> str:
    """The canonical text of ``parts``.

    Example:
        >>> describe("render", {"b": 1, "a": (2, 3)})
        '["render", {"a": [2, 3], "b": 1}]'
    """
    return json.dumps([_plain(p) for p in parts], sort_keys=True, separators=(", ", ": "))


def digest(*parts: Any, length: int = 16) -> str:
    """The first ``length`` hex digits of the SHA-256 of :func:`describe` of ``parts``.

    Example:
        >>> len(digest("scene.json", 64)), digest("a") == digest("a"), digest("a") == digest("b")
        (16, True, False)
    """
    return hashlib.sha256(describe(*parts).encode()).hexdigest()[:length]


def file_digest(path: str | os.PathLike[str], length: int = 16) -> str:
    """The first ``length`` hex digits of the SHA-256 of a file's bytes (an edited file gets a new key)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:length]
