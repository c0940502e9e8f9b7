"""Exact checkpoints of a :class:`~torchrt.film.Film` and the render state, in one EXR file.

A checkpoint lets an interrupted or progressive render continue where it stopped, with the same
result bit for bit as an uninterrupted one. One file holds:

* ``R``, ``G``, ``B``: a float32 preview of the mean colour, so any EXR viewer opens the
  checkpoint as an image (``read_exr`` gives it as ``color``). A film with one channel is shown
  grey, two channels as R, G (B = 0), more than three by its first three.
* ``film.stats.count``, ``film.stats.mean``, ``film.stats.m2`` and the same for ``film.even`` and
  ``film.odd``: the float64 buffers bit for bit, as exact 64-bit EXR channels (two 32-bit
  ``UINT`` channels per value holding the high and low halves of its bit pattern, e.g.
  ``film.stats.mean.R.hi`` / ``film.stats.mean.R.lo``; see :mod:`torchrt.io.exr`).
* ``state.<key>``: each per-pixel tensor of the state ((P,) or (P,K), e.g. ``next_index``, the
  next sample index of every pixel), exact as well; other dtypes than int64 / float64 are widened
  losslessly for storage (integers and bool to int64, floats to float64) and narrowed back on load.
* the header attribute ``torchrt.checkpoint``: JSON with the format name and version, the film
  size and the rest of the state (scene, seed, spp done, options, ...).

Pixel ``p`` of the film's (P,) and (P,C) buffers is pixel ``(x, y) = (p % width, p // width)`` of
the image (row-major), so the EXR channels show the buffers as images.

The write is atomic: the file is written beside the target under a temporary name, flushed to
disk and moved over the target with :func:`os.replace`, so a crash or an error mid-write leaves
the previous checkpoint intact.

The state goes through JSON: tuples come back as lists and non-str keys of nested dicts as str;
floats (inf and NaN included) come back exactly.
"""

from __future__ import annotations

import errno
import json
import os
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from torchrt.film.statistics import Film, PixelStats
from torchrt.io.exr import read_exr, read_exr_metadata, write_exr

__all__ = ["CHECKPOINT_ATTR", "CHECKPOINT_VERSION", "Checkpointer", "load_checkpoint", "save_checkpoint"]

#: The header attribute holding the checkpoint's JSON description.
CHECKPOINT_ATTR = "torchrt.checkpoint"
#: The format version written; :func:`load_checkpoint` reads this version only.
CHECKPOINT_VERSION = 1
_FORMAT = "torchrt-checkpoint"
_BUFFERS = ("stats", "even", "odd")
_FIELDS = ("count", "mean", "m2")
_WIDE = {
    torch.bool: torch.int64, torch.uint8: torch.int64, torch.int8: torch.int64, torch.int16: torch.int64,
    torch.int32: torch.int64, torch.int64: torch.int64, torch.float16: torch.float64,
    torch.bfloat16: torch.float64, torch.float32: torch.float64, torch.float64: torch.float64,
}  # fmt: skip
_DTYPES = {str(d).removeprefix("torch."): d for d in _WIDE}


def _channel(buffer: str, field: str) -> str:
    return f"film.{buffer}.{field}"


def _to_image(t: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """A (P,) or (P,K) per-pixel tensor as a (K,H,W) image (row-major pixels)."""
    t = t.detach().cpu()
    return t.reshape(height, width, -1).permute(2, 0, 1).contiguous()


def _from_image(img: torch.Tensor, shape: list[int]) -> torch.Tensor:
    """The inverse of :func:`_to_image`: a (1,K,H,W) image back to a (P,) or (P,K) tensor."""
    return img[0].permute(1, 2, 0).reshape(shape).contiguous()


def _preview(mean: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """(3,H,W) float32 preview of a (P,C) mean: grey for one channel, zero-padded or cut to three."""
    c = mean.shape[1]
    rgb = mean.expand(-1, 3) if c == 1 else torch.nn.functional.pad(mean, (0, 3 - c)) if c < 3 else mean[:, :3]
    return _to_image(rgb.float(), height, width)


def _film_channels(film: Film) -> dict[str, torch.Tensor]:
    """The film's nine float64 buffers as (C,H,W) images, checked against the film's size."""
    if not isinstance(film, Film):
        raise TypeError(f"save_checkpoint needs a torchrt.film.Film, got {type(film).__name__}")
    p, c = film.num_pixels, film.channels
    out = {}
    for buffer in _BUFFERS:
        stats = getattr(film, buffer)
        for field in _FIELDS:
            t = getattr(stats, field)
            want = (p,) if field == "count" else (p, c)
            if not isinstance(t, torch.Tensor) or t.dtype != torch.float64 or tuple(t.shape) != want:
                got = f"{t.dtype} {list(t.shape)}" if isinstance(t, torch.Tensor) else type(t).__name__
                raise ValueError(f"film.{buffer}.{field} must be a float64 tensor of shape {list(want)}, got {got}")
            out[_channel(buffer, field)] = _to_image(t, film.height, film.width)
    return out


def _split_state(state: Mapping[str, Any], film: Film) -> tuple[dict[str, Any], dict[str, torch.Tensor], dict]:
    """Split the state into its JSON part, its exact per-pixel images and their descriptions."""
    if not isinstance(state, Mapping):
        raise TypeError(f"checkpoint state must be a dict, got {type(state).__name__}")
    plain: dict[str, Any] = {}
    images: dict[str, torch.Tensor] = {}
    tensors: dict[str, dict[str, Any]] = {}
    p = film.num_pixels
    for key, value in state.items():
        if not isinstance(key, str):
            raise TypeError(f"checkpoint state keys must be str, got {key!r}")
        if not isinstance(value, torch.Tensor):
            plain[key] = value
            continue
        if value.ndim not in (1, 2) or value.shape[0] != p or 0 in value.shape:
            raise ValueError(
                f"state[{key!r}] is a tensor of shape {list(value.shape)}; only per-pixel tensors of shape "
                f"({p},) or ({p},K) (P = {film.width}x{film.height} pixels) are stored; store others as lists"
            )
        if value.dtype not in _WIDE:
            raise TypeError(f"state[{key!r}] has dtype {value.dtype}; only real integer, bool and float tensors")
        images[f"state.{key}"] = _to_image(value.to(_WIDE[value.dtype]), film.height, film.width)
        tensors[key] = {"dtype": str(value.dtype).removeprefix("torch."), "shape": list(value.shape)}
    return plain, images, tensors


def save_checkpoint(path: str | os.PathLike[str], film: Film, state: Mapping[str, Any]) -> Path:
    """Write a film and the render state to one EXR checkpoint, atomically.

    Args:
        path: the checkpoint file; parent folders are created, an existing file is replaced only
            once the new one is completely on disk.
        film: the film; its buffers (on any device) are stored bit for bit.
        state: the render state: JSON-serialisable values (scene, seed, spp done, options, ...)
            and per-pixel tensors of shape (P,) or (P,K) (e.g. ``next_index``, the int64 next
            sample index of every pixel), stored exactly.

    Returns:
        The path written.

    Raises:
        TypeError: ``film`` is not a Film; the state is not a dict with str keys, has a value
            that JSON cannot serialise, or a tensor of a complex or other non-real dtype.
        ValueError: a film buffer of the wrong dtype or shape; a state tensor that is not per-pixel.
        OSError: the file cannot be written (the previous checkpoint, if any, is left as it was).

    Example:
        >>> import tempfile
        >>> film = Film(1, 2)
        >>> film.add(torch.tensor([0, 1]), torch.tensor([0, 1]), torch.tensor([[0.1, 0.2, 0.3], [1.0, 2.0, 3.0]]))
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     p = save_checkpoint(Path(tmp) / "ck.exr", film, {"seed": 7, "next_index": torch.tensor([1, 2])})
        ...     back, state = load_checkpoint(p, expect=(1, 2, 3))
        >>> torch.equal(back.stats.mean, film.stats.mean), state
        (True, {'seed': 7, 'next_index': tensor([1, 2])})
    """
    channels = _film_channels(film)
    plain, images, tensors = _split_state(state, film)
    header = {
        "format": _FORMAT,
        "version": CHECKPOINT_VERSION,
        "film": {"width": film.width, "height": film.height, "channels": film.channels},
        "state": plain,
        "tensors": tensors,
        "order": list(state),
    }
    try:
        text = json.dumps(header, ensure_ascii=False)
    except (TypeError, ValueError) as e:
        raise TypeError(f"checkpoint state is not JSON-serialisable: {e}") from e
    preview = {"color": _preview(film.stats.mean.detach().cpu(), film.height, film.width)}

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.{uuid.uuid4().hex[:12]}.tmp")
    try:
        write_exr(tmp, preview, {CHECKPOINT_ATTR: text}, exact=channels | images)
        with tmp.open("rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_folder(out.parent)
    return out


def _fsync_folder(folder: Path) -> None:
    """Flush a folder's entries (the rename) to disk where the platform allows it."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _describe(p: Path, meta: Mapping[str, Any]) -> dict[str, Any]:
    """The checkpoint's parsed and checked JSON description."""
    if CHECKPOINT_ATTR not in meta:
        raise ValueError(f"{p}: not a torchrt checkpoint: the EXR header has no {CHECKPOINT_ATTR!r} attribute")
    try:
        desc = json.loads(meta[CHECKPOINT_ATTR])
    except (TypeError, json.JSONDecodeError) as e:
        raise ValueError(f"{p}: not a torchrt checkpoint: its {CHECKPOINT_ATTR!r} attribute is not JSON ({e})") from e
    if not isinstance(desc, dict) or desc.get("format") != _FORMAT:
        raise ValueError(f"{p}: not a torchrt checkpoint: {CHECKPOINT_ATTR!r} does not name the {_FORMAT!r} format")
    if desc.get("version") != CHECKPOINT_VERSION:
        raise ValueError(
            f"{p}: torchrt checkpoint version {desc.get('version')!r} is not supported "
            f"(this torchrt reads version {CHECKPOINT_VERSION})"
        )
    size = desc.get("film")
    keys = ("width", "height", "channels")
    ok = isinstance(size, dict) and all(isinstance(size.get(k), int) and size[k] >= 1 for k in keys)
    ok = ok and isinstance(desc.get("state"), dict) and isinstance(desc.get("tensors"), dict)
    ok = ok and isinstance(desc.get("order"), list)
    for spec in desc.get("tensors", {}).values() if ok else ():
        ok = ok and isinstance(spec, dict) and spec.get("dtype") in _DTYPES and isinstance(spec.get("shape"), list)
    if not ok:
        raise ValueError(f"{p}: malformed torchrt checkpoint: {CHECKPOINT_ATTR!r} lacks the film size or state")
    return desc


def load_checkpoint(
    path: str | os.PathLike[str],
    expect: tuple[int, int, int] | None = None,
    device: torch.device | str = "cpu",
) -> tuple[Film, dict[str, Any]]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Args:
        path: the checkpoint file.
        expect: ``(height, width, channels)`` the film must have (the render being resumed);
            ``None`` accepts any size.
        device: where the loaded film's buffers and the state tensors are put.

    Returns:
        ``(film, state)``: the film, equal bit for bit to the one saved, and the state, with its
        keys in the order saved and its tensors in their original dtypes and shapes.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: the file is not an EXR file, or not a torchrt checkpoint (the message names
            the file and what is missing), or of another format version; the film size differs
            from ``expect``.
        TypeError: ``expect`` is not three ints.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(errno.ENOENT, "no such checkpoint file", str(p))
    if expect is not None and (len(expect) != 3 or not all(isinstance(n, int) for n in expect)):
        raise TypeError(f"expect must be (height, width, channels) ints, got {expect!r}")
    try:
        meta = read_exr_metadata(p)
    except ValueError as e:
        raise ValueError(f"not a torchrt checkpoint: {e}") from e
    desc = _describe(p, meta)
    size = desc["film"]
    width, height, channels = size["width"], size["height"], size["channels"]
    if expect is not None and tuple(expect) != (height, width, channels):
        h, w, c = expect
        raise ValueError(
            f"{p}: the checkpoint's film is {width}x{height} with {channels} channels, but "
            f"{w}x{h} with {c} channels is expected (a checkpoint of another render?)"
        )
    images = read_exr(p)
    pixels = width * height
    need = {_channel(b, f): (torch.float64, 1 if f == "count" else channels) for b in _BUFFERS for f in _FIELDS}
    for key, spec in desc["tensors"].items():
        shape = spec["shape"]
        if len(shape) not in (1, 2) or shape[0] != pixels or not all(isinstance(n, int) and n >= 1 for n in shape):
            raise ValueError(f"{p}: corrupt torchrt checkpoint: state tensor {key!r} has shape {shape}, not per-pixel")
        need[f"state.{key}"] = (_WIDE[_DTYPES[spec["dtype"]]], shape[1] if len(shape) == 2 else 1)
    missing = [name for name in need if name not in images]
    if missing:
        raise ValueError(f"{p}: incomplete torchrt checkpoint: missing exact channel(s) {', '.join(missing)}")
    for name, (dtype, c) in need.items():
        img = images[name]
        if img.dtype != dtype or tuple(img.shape) != (1, c, height, width):
            raise ValueError(
                f"{p}: corrupt torchrt checkpoint: channel {name!r} is {img.dtype} {list(img.shape)}, "
                f"expected {dtype} {[1, c, height, width]}"
            )

    film = Film(height, width, channels, device)
    for buffer in _BUFFERS:
        shapes = {f: [pixels] if f == "count" else [pixels, channels] for f in _FIELDS}
        fields = {f: _from_image(images[_channel(buffer, f)], shape).to(device) for f, shape in shapes.items()}
        setattr(film, buffer, PixelStats(**fields))
    state: dict[str, Any] = {}
    for key in desc["order"]:
        if key in desc["tensors"]:
            spec = desc["tensors"][key]
            state[key] = _from_image(images[f"state.{key}"], spec["shape"]).to(device, _DTYPES[spec["dtype"]])
        elif key in desc["state"]:
            state[key] = desc["state"][key]
    return film, state


class Checkpointer:
    """Writes a render's accumulator to ``path`` at most every ``every`` seconds, and on demand.

    Args:
        path: the checkpoint file, or None (then nothing is ever written).
        every: seconds between checkpoints.
        key: the render's description (:meth:`torchrt.rendering.RenderSettings.key`), stored so
            that a resume refuses a checkpoint of another render.
        acc: the :class:`~torchrt.film.accumulator.Accumulator`.
        height: image height.
        width: image width.
    """

    def __init__(self, path: str | os.PathLike[str] | None, every: float, key: str, acc: Any, height: int,
                 width: int) -> None:  # fmt: skip
        import time

        self.path = Path(path) if path is not None else None
        self.every, self.key, self.acc = every, key, acc
        self.height, self.width = height, width
        self._clock = time.monotonic
        self._last = self._clock()

    def tick(self) -> None:
        """Save if ``every`` seconds have passed since the last save."""
        if self.path is not None and self._clock() - self._last >= self.every:
            self.save()

    def save(self) -> None:
        """Save now (no-op without a path)."""
        if self.path is None:
            return
        save_checkpoint(self.path, self.acc.film, self.acc.state(self.key, self.height, self.width))
        self._last = self._clock()
