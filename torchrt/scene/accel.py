"""Which accelerator answers a scene's ray queries: the native kernel or the tensor traversal (docs/ray-queries.md)."""

from __future__ import annotations

import os

__all__ = ["ACCELS", "default_accel"]

#: Accelerator choices of :class:`Scene` (and of ``TORCHRT_ACCEL``).
ACCELS = ("auto", "native", "tensor")


def default_accel() -> str:
    """The accelerator ``TORCHRT_ACCEL`` asks for (``"auto"`` when unset).

    Raises:
        ValueError: the variable holds something other than one of :data:`ACCELS`.
    """
    value = os.environ.get("TORCHRT_ACCEL", "auto").strip().lower() or "auto"
    if value not in ACCELS:
        raise ValueError(f"TORCHRT_ACCEL must be one of {', '.join(ACCELS)}; got {value!r}")
    return value
