"""Input checks at public entry points (after kornia's ``KORNIA_CHECK_SHAPE``).

Checks run at API boundaries only, never inside per-bounce kernels. ``TORCHRT_CHECKS=0``
turns the cheap shape checks off; the finiteness checks on scene data always run because a
NaN vertex would otherwise poison every image silently.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import torch

__all__ = ["ShapeError", "check", "check_finite", "check_samples", "check_shape", "checks_enabled"]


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


def check_samples(pixel: torch.Tensor, values: torch.Tensor, channels: int, num_pixels: int,
                  index: torch.Tensor | None = None) -> None:  # fmt: skip
    """Check a batch of samples before it is merged into a film: shapes, pixel range, finite values.

    Args:
        pixel: (N,) pixel index of each sample.
        values: (N, channels) sample values.
        channels: values per sample.
        num_pixels: the film's pixels; indices must lie in ``[0, num_pixels)``.
        index: optional (N,) sample indices.

    Raises:
        ValueError: mismatched shapes, a pixel out of range, or a non-finite value (so that a film
            is never poisoned by a NaN: nothing is merged then).

    Example:
        >>> check_samples(torch.tensor([0, 1]), torch.ones(2, 3), 3, 2)
        >>> check_samples(torch.tensor([2]), torch.ones(1, 3), 3, 2)
        Traceback (most recent call last):
        ...
        ValueError: pixel indices must lie in [0, 2)
    """
    if values.ndim != 2 or values.shape[1] != channels:
        raise ValueError(f"values must be (N, {channels}), got {list(values.shape)}")
    n = values.shape[0]
    if pixel.shape != (n,) or (index is not None and index.shape != (n,)):
        got = list(pixel.shape) if index is None else f"{list(pixel.shape)} and {list(index.shape)}"
        raise ValueError(f"pixel{'' if index is None else ' and index'} must be ({n},), got {got}")
    if pixel.numel() and (int(pixel.min()) < 0 or int(pixel.max()) >= num_pixels):
        raise ValueError(f"pixel indices must lie in [0, {num_pixels})")
    if not bool(torch.isfinite(values).all()):
        raise ValueError("non-finite sample values; refusing to merge them into the film")
