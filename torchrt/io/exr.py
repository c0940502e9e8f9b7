"""Multi-layer OpenEXR files of render outputs: every channel as 32-bit float, ZIP-compressed (lossless).

Channel naming (the EXR channel names of each :data:`~torchrt.channels.CHANNELS` entry):

=============  ======================================================
channel        EXR channels
=============  ======================================================
``color``      ``R``, ``G``, ``B`` (the default layer, so any viewer shows it)
``albedo``     ``albedo.R``, ``albedo.G``, ``albedo.B``
``emission``   ``emission.R``, ``emission.G``, ``emission.B``
``variance``   ``variance.R``, ``variance.G``, ``variance.B``
``normal``     ``normal.X``, ``normal.Y``, ``normal.Z``
``position``   ``position.X``, ``position.Y``, ``position.Z``
``depth``      ``depth.Z`` (``Z`` is OpenEXR's standard depth name)
``motion``     ``motion.X``, ``motion.Y``
``moments``    ``moments.M1``, ``moments.M2`` (mean luminance and mean squared luminance of the samples)
``mesh_id``    ``mesh_id.id`` (``id`` is OpenEXR's standard object-id name; stored as float, -1 = none)
``spp``        ``spp.Y`` (``Y`` is OpenEXR's standard single-value name)
``nonfinite``  ``nonfinite.R``, ``nonfinite.G``, ``nonfinite.B`` (dropped non-finite samples per channel)
other names    ``name.R``, ``name.G``, ``name.B``, ``name.A`` (the first C of them, C in 1..4)
=============  ======================================================

:func:`read_exr` maps these back. Channels of files written elsewhere are read as well: a layer
``name.*`` becomes ``name`` (suffixes in R,G,B,A or X,Y,Z,W order when they are a subset of
those, else in the file's alphabetical order), and default-layer channels other than R, G, B
keep their own names (``A`` stays ``A``). HALF and UINT pixels are converted to float32.

Metadata are header attributes: ``str`` as string, ``int`` as 32-bit int, ``float`` as double
(``double`` attribute, so a float round-trips exactly; OpenEXR's plain ``float`` attribute is
32-bit).

Exact 64-bit channels (``write_exr(..., exact={name: tensor})``) hold float64 or int64 images
losslessly, for checkpoints of accumulation buffers. Each component ``s`` of a channel ``name``
is stored as two 32-bit ``UINT`` EXR channels holding the value's bit pattern:
``name.s.hi`` (bits 63..32) and ``name.s.lo`` (bits 31..0), with ``s`` in ``R``, ``G``, ``B``,
``A`` for up to four components and ``0``, ``1``, ... beyond. ZIP is lossless, so every bit
survives: -0.0, subnormals, inf and NaN payloads alike. The header attribute ``torchrt.exact``
(JSON: name to ``{"dtype": "float64" | "int64", "components": [...]}``) declares them, and
:func:`read_exr` returns those channels as (1,C,H,W) float64 / int64 tensors; without the
attribute (files from elsewhere) ``UINT`` channels are read as float32 like any other.
(The OpenEXR >= 3.3 bindings write a ``uint32`` array as a ``UINT`` channel, so no float
bit-pattern fallback is needed.)
"""

from __future__ import annotations

import errno
import json
import numbers
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from torchrt.channels import CHANNELS

__all__ = ["EXR_CHANNELS", "read_exr", "read_exr_metadata", "write_exr"]

_RGB = ("R", "G", "B")
_XYZ = ("X", "Y", "Z")
_GENERIC = ("R", "G", "B", "A")

_NAMED: dict[str, tuple[str, ...]] = {
    "color": _RGB, "albedo": _RGB, "normal": _XYZ, "depth": ("Z",), "position": _XYZ,
    "mesh_id": ("id",), "emission": _RGB, "motion": ("X", "Y"), "moments": ("M1", "M2"), "variance": _RGB,
    "relative_variance": _RGB,
    "spp": ("Y",), "nonfinite": _RGB,
}  # fmt: skip

#: EXR channel suffixes of each known channel (``color`` is written without a layer prefix); a
#: channel added to CHANNELS without a naming in _NAMED gets the generic suffixes.
_SUFFIXES = {name: _NAMED.get(name, _GENERIC[:width]) for name, width in CHANNELS.items()}

#: The full EXR channel names of each known channel, in channel order.
EXR_CHANNELS: dict[str, tuple[str, ...]] = {
    name: _SUFFIXES[name] if name == "color" else tuple(f"{name}.{s}" for s in _SUFFIXES[name]) for name in CHANNELS
}

#: The header attribute declaring the exact 64-bit channels (JSON), and the dtypes they may have.
_EXACT_ATTR = "torchrt.exact"
_EXACT_DTYPES: dict[str, type[np.generic]] = {"float64": np.float64, "int64": np.int64}
_HALVES = ("hi", "lo")

# Header attributes that describe the file's structure; metadata may not use these names, and
# read_exr_metadata leaves them out.
_STRUCTURAL = frozenset({
    "channels", "compression", "dataWindow", "displayWindow", "lineOrder", "pixelAspectRatio",
    "screenWindowCenter", "screenWindowWidth", "type", "tiles", "name", "version", "chunkCount",
    "maxSamplesPerPixel", _EXACT_ATTR,
})  # fmt: skip

_FULL_RES = "only full-resolution channels are read"

_MAGIC = b"\x76\x2f\x31\x01"
_MAX_NAME_BYTES = 255  # OpenEXR's long-name limit; longer names are dropped silently by the library
_INT32 = (-(2**31), 2**31 - 1)


def _openexr() -> Any:
    """Import the OpenEXR bindings lazily (an optional-at-import-time dependency)."""
    try:
        import OpenEXR
    except ImportError as e:
        raise ImportError("EXR I/O needs the `OpenEXR` package (>= 3.3): pip install 'OpenEXR>=3.3'") from e
    if not hasattr(OpenEXR, "File"):
        raise ImportError(
            f"EXR I/O needs the `OpenEXR` package >= 3.3 (the OpenEXR.File API); found {OpenEXR.__version__}"
        )
    return OpenEXR


def _check_name(name: str, what: str) -> None:
    if "\0" in name or not name:
        raise ValueError(f"{what} {name!r}: names must be non-empty and contain no NUL character")
    if len(name.encode()) > _MAX_NAME_BYTES:
        raise ValueError(f"{what} {name[:40]!r}...: names are limited to {_MAX_NAME_BYTES} bytes in OpenEXR")


def _exr_names(name: str, width: int) -> tuple[str, ...]:
    return EXR_CHANNELS[name] if name in EXR_CHANNELS else tuple(f"{name}.{s}" for s in _GENERIC[:width])


def _image(name: object, t: object) -> torch.Tensor:
    """Validate one channel and return it as a contiguous (C,H,W) float32 CPU tensor."""
    if not isinstance(name, str):
        raise TypeError(f"channel names must be str, got {name!r}")
    _check_name(name, "channel")
    if not isinstance(t, torch.Tensor):
        raise TypeError(f"channel {name!r} must be a torch.Tensor, got {type(t).__name__}")
    img = t[0] if t.ndim == 4 and t.shape[0] == 1 else t
    if name in CHANNELS:
        want = f"(1,{CHANNELS[name]},H,W) or ({CHANNELS[name]},H,W)"
        widths: tuple[int, ...] = (CHANNELS[name],)
    else:
        want, widths = "(1,C,H,W) or (C,H,W) with C in 1..4", (1, 2, 3, 4)
    if img.ndim != 3 or img.shape[0] not in widths or img.shape[1] == 0 or img.shape[2] == 0:
        raise ValueError(f"channel {name!r} must be {want} with H, W >= 1, got {list(t.shape)}")
    if not t.is_floating_point():
        raise TypeError(f"channel {name!r} must be a floating-point tensor, got {t.dtype} (convert with .float())")
    _check_name(_exr_names(name, img.shape[0])[-1], "channel")
    return img.detach().to("cpu", torch.float32).contiguous()


def _exact_components(channels: int) -> tuple[str, ...]:
    """Component suffixes of an exact channel with ``channels`` components."""
    return _GENERIC[:channels] if channels <= len(_GENERIC) else tuple(str(i) for i in range(channels))


def _exact_image(name: object, t: object, taken: Mapping[str, object]) -> torch.Tensor:
    """Validate one exact channel and return it as a contiguous (C,H,W) float64 or int64 CPU tensor."""
    if not isinstance(name, str):
        raise TypeError(f"exact channel names must be str, got {name!r}")
    _check_name(name, "exact channel")
    if name in taken:
        raise ValueError(f"channel {name!r} is given both as an exact and as a float32 channel")
    if not isinstance(t, torch.Tensor):
        raise TypeError(f"exact channel {name!r} must be a torch.Tensor, got {type(t).__name__}")
    if t.dtype not in (torch.float64, torch.int64):
        raise TypeError(f"exact channel {name!r} must be float64 or int64, got {t.dtype}")
    img = t[0] if t.ndim == 4 and t.shape[0] == 1 else t
    if img.ndim != 3 or 0 in img.shape:
        raise ValueError(f"exact channel {name!r} must be (1,C,H,W) or (C,H,W) with C, H, W >= 1, got {list(t.shape)}")
    _check_name(f"{name}.{_exact_components(img.shape[0])[-1]}.{_HALVES[0]}", "channel")
    return img.detach().to("cpu").contiguous()


def _split64(plane: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The high and low 32 bits of a float64 / int64 plane's bit patterns, as uint32 planes."""
    bits = plane.view(np.uint64)
    return (bits >> np.uint64(32)).astype(np.uint32), (bits & np.uint64(0xFFFFFFFF)).astype(np.uint32)


def _join64(hi: np.ndarray, lo: np.ndarray, dtype: type[np.generic]) -> np.ndarray:
    """The inverse of :func:`_split64`."""
    return ((hi.astype(np.uint64) << np.uint64(32)) | lo.astype(np.uint64)).view(dtype)


def _attribute(key: object, value: object) -> object:
    """Validate one metadata entry and return the value as the OpenEXR bindings take it."""
    if not isinstance(key, str):
        raise TypeError(f"metadata keys must be str, got {key!r}")
    _check_name(key, "metadata key")
    if key in _STRUCTURAL:
        raise ValueError(f"metadata key {key!r} is a structural EXR header attribute; pick another name")
    if isinstance(value, str):
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"metadata {key!r} must be str, int or float, got {type(value).__name__}")
    if isinstance(value, numbers.Integral):
        if not _INT32[0] <= int(value) <= _INT32[1]:
            raise ValueError(f"metadata {key!r} = {value} does not fit a 32-bit EXR int attribute; store it as a str")
        return int(value)
    return np.array([float(value)], dtype=np.float64)  # a 1-element float64 array is written as a `double`


def write_exr(
    path: str | os.PathLike[str],
    output: Mapping[str, torch.Tensor],
    metadata: Mapping[str, str | int | float] | None = None,
    *,
    exact: Mapping[str, torch.Tensor] | None = None,
) -> Path:
    """Write render channels to one multi-layer EXR file, all 32-bit float, ZIP-compressed.

    Args:
        path: output file; parent folders are created, an existing file is replaced.
        output: channel name to a (1,C,H,W) or (C,H,W) floating-point tensor, e.g. a
            :class:`~torchrt.channels.RenderOutput`. Known names must have the widths of
            :data:`~torchrt.channels.CHANNELS`; other names may have 1 to 4 channels.
            Float64 is rounded to float32; NaN and inf are stored as they are.
        metadata: header attributes (``spp``, ``seed``, ``sampler``, ...): ``str``, ``int``
            (32-bit) or ``float`` (stored as double).
        exact: channels stored bit for bit: name to a (1,C,H,W) or (C,H,W) float64 or int64
            tensor, any C >= 1, as two UINT EXR channels ``name.s.hi`` / ``name.s.lo`` per
            component (see the module docstring). Names may not repeat those of ``output``.

    Returns:
        The path written.

    Raises:
        ValueError: no channels; a channel of the wrong shape (the message names the channel and
            the expected shape); channels of different sizes; a metadata int outside 32 bits or a
            key that is a structural header name; a name over 255 bytes or with a NUL; a name
            both in ``output`` and in ``exact``.
        TypeError: a channel that is not a floating-point tensor; an exact channel that is not
            float64 or int64; metadata of another type.
        ImportError: the ``OpenEXR`` package is missing.
        OSError: the file cannot be written.

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     p = write_exr(Path(tmp) / "a" / "out.exr", {"color": torch.ones(1, 3, 2, 4)}, {"spp": 16})
        ...     read_exr(p)["color"].shape, read_exr_metadata(p)
        (torch.Size([1, 3, 2, 4]), {'spp': 16})
    """
    exr = _openexr()
    if not isinstance(output, Mapping) or not isinstance(exact, Mapping | None) or not (output or exact):
        raise ValueError("write_exr needs a non-empty mapping of channel name to tensor")
    images = {name: _image(name, t) for name, t in output.items()}
    exact_images = {name: _exact_image(name, t, images) for name, t in (exact or {}).items()}
    sizes = {name: tuple(img.shape[1:]) for name, img in (images | exact_images).items()}
    first = next(iter(sizes))
    for name, size in sizes.items():
        if size != sizes[first]:
            raise ValueError(
                f"channel {name!r} is {size[0]}x{size[1]} (HxW) but channel {first!r} is "
                f"{sizes[first][0]}x{sizes[first][1]}; all channels of one EXR file must have the same size"
            )
    header: dict[str, object] = {k: _attribute(k, v) for k, v in (metadata or {}).items()}
    header |= {"compression": exr.ZIP_COMPRESSION, "type": exr.scanlineimage}
    pixels = {}
    for name, img in images.items():
        for exr_name, plane in zip(_exr_names(name, img.shape[0]), img.numpy(), strict=True):
            pixels[exr_name] = np.ascontiguousarray(plane, dtype=np.float32)  # float32 arrays -> FLOAT channels
    declared: dict[str, dict[str, object]] = {}
    for name, img in exact_images.items():
        components = _exact_components(img.shape[0])
        declared[name] = {"dtype": str(img.dtype).removeprefix("torch."), "components": list(components)}
        for s, plane in zip(components, img.numpy(), strict=True):
            for half, bits in zip(_HALVES, _split64(plane), strict=True):
                pixels[f"{name}.{s}.{half}"] = bits  # uint32 arrays -> UINT channels; names never collide
    if declared:
        header[_EXACT_ATTR] = json.dumps(declared)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        with exr.File(header, pixels) as f:
            f.write(str(out))
    except (RuntimeError, exr.error) as e:
        raise OSError(f"{out}: cannot write EXR file: {e}") from e
    return out


def _open(path: str | os.PathLike[str], header_only: bool) -> tuple[Any, Path]:
    """Open an EXR file with clear errors for a missing file, a folder or a file that is not EXR."""
    exr = _openexr()
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(errno.ENOENT, "no such EXR file", str(p))
    if p.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a folder, not an EXR file", str(p))
    with p.open("rb") as fh:
        if fh.read(4) != _MAGIC:
            raise ValueError(f"{p}: not an OpenEXR file (no EXR magic number)")
    try:
        f = exr.File(str(p), separate_channels=True, header_only=header_only)
    except (RuntimeError, exr.error) as e:
        raise ValueError(f"{p}: cannot read EXR file (corrupt or truncated?): {e}") from e
    if len(f.parts) != 1:
        raise ValueError(f"{p}: multi-part EXR files ({len(f.parts)} parts) are not supported")
    return f, p


def _order(suffixes: set[str], known: tuple[str, ...] | None) -> list[str]:
    if known is not None and set(known) == suffixes:
        return list(known)
    for order in (_GENERIC, ("X", "Y", "Z", "W")):
        if suffixes <= set(order):
            return [s for s in order if s in suffixes]
    return sorted(suffixes)


def read_exr(path: str | os.PathLike[str]) -> dict[str, torch.Tensor]:
    """Read the channels of an EXR file as (1,C,H,W) float32 tensors (the inverse of :func:`write_exr`).

    Args:
        path: the EXR file.

    Returns:
        Channel name to tensor: known channels first in :data:`~torchrt.channels.CHANNELS`
        order, then any others in the file's order, then the exact 64-bit channels declared in
        the header, as (1,C,H,W) float64 / int64, in the order written. Values are bit-exact for
        FLOAT files and for exact channels.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: the file is not an EXR file, is corrupt, is multi-part or deep, or has
            subsampled channels or two channels that map to the same name; an exact channel
            declared in the header is malformed or misses an EXR channel.
        ImportError: the ``OpenEXR`` package is missing.

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     p = write_exr(Path(tmp) / "d.exr", {"depth": torch.tensor([[[[1.5, float("inf")]]]])})
        ...     read_exr(p)
        {'depth': tensor([[[[1.5000,    inf]]]])}
    """
    f, p = _open(path, header_only=False)
    with f:  # File.__exit__ empties the channel dict: take copies of the pixels inside
        planes = {name: np.array(ch.pixels, copy=True) for name, ch in f.channels().items()}
        declared = f.header().get(_EXACT_ATTR)
    exact = _read_exact(p, declared, planes) if declared is not None else {}
    layers: dict[str, dict[str, np.ndarray]] = {}
    for exr_name, px in planes.items():
        layer, _, suffix = exr_name.rpartition(".")
        if not layer and suffix in _RGB and {"R", "G", "B"} <= planes.keys():
            layer = "color"
        elif not layer:
            layer, suffix = exr_name, ""
        if suffix in layers.setdefault(layer, {}):
            raise ValueError(f"{p}: EXR channel {exr_name!r} maps to channel {layer!r} twice")
        if not isinstance(px, np.ndarray) or px.dtype not in (np.float32, np.float16, np.uint32) or px.ndim != 2:
            raise ValueError(f"{p}: EXR channel {exr_name!r} is not a flat image of float/half/uint pixels (deep?)")
        layers[layer][suffix] = px
    out: dict[str, torch.Tensor] = {}
    names = [n for n in CHANNELS if n in layers] + [n for n in layers if n not in CHANNELS]
    for name in names:
        layer = layers[name]
        planes_ = [layer[s] for s in _order(set(layer), _SUFFIXES.get(name))]
        if len({a.shape for a in planes_}) != 1 or (out and planes_[0].shape != next(iter(out.values())).shape[2:]):
            raise ValueError(f"{p}: channel {name!r} has subsampled planes; {_FULL_RES}")
        out[name] = torch.from_numpy(np.stack(planes_).astype(np.float32, copy=False))[None]
    for name, t in exact.items():
        if name in out:
            raise ValueError(f"{p}: exact channel {name!r} has the name of a float32 channel")
        if out and t.shape[2:] != next(iter(out.values())).shape[2:]:
            raise ValueError(f"{p}: exact channel {name!r} has subsampled planes; {_FULL_RES}")
        out[name] = t
    return out


def _read_exact(p: Path, declared: object, planes: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    """Decode (and remove from ``planes``) the exact 64-bit channels the header attribute declares."""
    try:
        table = json.loads(declared) if isinstance(declared, str) else None
    except json.JSONDecodeError:
        table = None
    ok = isinstance(table, dict) and all(
        isinstance(v, dict)
        and v.get("dtype") in _EXACT_DTYPES
        and isinstance(v.get("components"), list)
        and v["components"]
        and all(isinstance(s, str) for s in v["components"])
        for v in table.values()
    )
    if not ok:
        raise ValueError(f"{p}: malformed {_EXACT_ATTR!r} header attribute: {str(declared)[:80]!r}")
    out: dict[str, torch.Tensor] = {}
    for name, spec in table.items():
        dtype = _EXACT_DTYPES[spec["dtype"]]
        comps = []
        for s in spec["components"]:
            halves = []
            for half in _HALVES:
                exr_name = f"{name}.{s}.{half}"
                if exr_name not in planes:
                    raise ValueError(f"{p}: exact channel {name!r} misses its EXR channel {exr_name!r}")
                px = planes.pop(exr_name)
                if not isinstance(px, np.ndarray) or px.dtype != np.uint32 or px.ndim != 2:
                    raise ValueError(f"{p}: EXR channel {exr_name!r} of exact channel {name!r} is not a UINT plane")
                halves.append(px)
            if halves[0].shape != halves[1].shape or (comps and halves[0].shape != comps[0].shape):
                raise ValueError(f"{p}: exact channel {name!r} has subsampled planes; {_FULL_RES}")
            comps.append(_join64(halves[0], halves[1], dtype))
        out[name] = torch.from_numpy(np.stack(comps))[None]
    return out


def read_exr_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read the header attributes of an EXR file, leaving out the structural ones (channels, compression, windows, ...).

    Args:
        path: the EXR file.

    Returns:
        Attribute name to value: ``str``, ``int`` and ``float`` (``float`` and ``double``
        attributes) as Python values; other attribute types as the OpenEXR bindings return them.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: the file is not an EXR file, or is corrupt or multi-part.
        ImportError: the ``OpenEXR`` package is missing.

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     p = write_exr(Path(tmp) / "m.exr", {"spp": torch.ones(1, 1, 1, 1)}, {"sampler": "sobol", "t": 0.1})
        ...     read_exr_metadata(p)
        {'sampler': 'sobol', 't': 0.1}
    """
    f, _ = _open(path, header_only=True)
    with f:
        header = dict(f.header())
    return {key: _plain(value) for key, value in sorted(header.items()) if key not in _STRUCTURAL}


def _plain(value: object) -> object:
    """A header attribute value as a Python scalar where it is one."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64 and value.shape == (1,):
        return float(value[0])  # the bindings return a `double` attribute as a 1-element float64 array
    if isinstance(value, np.generic):
        return value.item()
    return value
