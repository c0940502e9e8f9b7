"""Input checks at public entry points (after kornia's ``KORNIA_CHECK_SHAPE``).

Checks run at API boundaries only, never inside per-bounce kernels. ``TORCHRT_CHECKS=0``
turns the cheap shape checks off; the finiteness checks on scene data always run because a
NaN vertex would otherwise poison every image silently.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import torch

__all__ = ["ShapeError", "check", "check_finite", "check_shape", "checks_enabled"]


class ShapeError(ValueError):
    """A tensor has the wrong shape; the message gives the expected and the actual shape."""


def checks_enabled() -> bool:
    """Whether ``TORCHRT_CHECKS`` (default on) enables boundary checks."""
    return os.environ.get("TORCHRT_CHECKS", "1") not in ("0", "false", "False")


def check(condition: bool, message: str, error: type[Exception] = ValueError) -> None:
    """Raise ``error(message)`` unless ``condition`` holds."""
    if not condition:
        raise error(message)


def check_shape(x: object, shape: Sequence[str | int], name: str = "tensor") -> None:
    """Check that ``x`` is a tensor whose dimensions match ``shape``.

    Integers must match exactly; letters only count a dimension (kornia semantics);
    ``"*"`` as the first entry allows any number of leading dimensions.

    Raises:
        TypeError: ``x`` is not a tensor.
        ShapeError: the dimensions do not match.

    Example:
        >>> check_shape(torch.zeros(4, 3), ["N", 3], "origins")
    """
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if not checks_enabled():
        return
    dims = list(shape)
    actual = tuple(x.shape)
    if dims and dims[0] == "*":
        dims = dims[1:]
        ok = len(actual) >= len(dims)
        actual_tail = actual[len(actual) - len(dims) :] if ok else actual
    else:
        ok = len(actual) == len(dims)
        actual_tail = actual
    if ok:
        for want, got in zip(dims, actual_tail, strict=True):
            if isinstance(want, int) and want != got:
                ok = False
                break
    if not ok:
        raise ShapeError(f"{name} must have shape {list(shape)}, got {list(actual)}")


def check_finite(x: torch.Tensor, name: str) -> None:
    """Raise ``ValueError`` naming ``name`` and the first bad row if ``x`` holds NaN or Inf."""
    bad = ~torch.isfinite(x)
    if bool(bad.any()):
        rows = bad.reshape(x.shape[0], -1).any(dim=1).nonzero().flatten()
        raise ValueError(f"{name} holds {int(bad.sum())} non-finite values (NaN or Inf); first bad row: {int(rows[0])}")
