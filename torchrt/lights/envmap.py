"""Infinite lights: an environment map (latitude-longitude image) and a constant environment.

Both answer ``eval(d)`` (radiance arriving along escaping ray directions ``d``), ``sample(u)``
(a direction, its radiance and its pdf per unit solid angle), ``pdf(wi)`` and ``power(r)``.

**Mapping (Mitsuba 3's** ``envmap`` **plugin, exactly).** A world direction is taken to the
emitter's frame, ``d_local = to_world^-1 d``, then

    u = atan2(d_local.x, -d_local.z) / (2 pi),    v = acos(d_local.y) / pi,

so ``+y`` is up (image row 0, ``v = 0``), the image's horizontal centre (``u = 0.5``) looks
along ``+z`` and ``u = 0.25`` along ``+x``. Lookups are bilinear over texel centres at
``u = (i + 0.5) / W`` (columns wrap around) and ``v = j / (H - 1)`` (row 0 *is* the north pole,
row ``H - 1`` the south pole; no half-texel vertical offset): ``x = frac(u - 0.5 / W) * W``,
``y = v * (H - 1)``, cell ``(min(floor x, W - 1), min(floor y, H - 2))``, and the result times
``scale``. At the exact poles Mitsuba's ``u`` depends on the sign of zero; that measure-zero
set is the only place where the two may differ.

**Sampling.** The bilinear radiance is piecewise bilinear on the ``W x (H - 1)`` cells between
texel centres. Each cell gets the exact integral over its solid angle of the bilinear luminance
(of the RGB clamped at 0); a :class:`~torchrt.sampling.distribution2d.PiecewiseConstant2D` over
these masses picks a cell, and the direction is uniform in ``(phi, cos theta)`` within it. The
density per unit solid angle is therefore constant on each cell, ``P(cell) / solid_angle(cell)``:
finite at the poles (unlike ``pdf_uv / (2 pi^2 sin theta)``, which this scheme equals in the
limit of fine rows), and positive wherever ``eval`` is (a cell whose four texels are black is
black inside). The sampling density is piecewise constant while ``eval`` is bilinear; the
estimator ``eval / pdf`` is unbiased.

References:
    W. Jakob et al., Mitsuba 3, ``src/emitters/envmap.cpp`` (mapping and bilinear lookup);
    pbrt-v4 ``ImageInfiniteLight`` and ``PiecewiseConstant2D``; G. Ward, "Real Pixels",
    Graphics Gems II, 1991 (the RGBE ``.hdr`` format).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import torch

from torchrt.channels import luminance
from torchrt.sampling.distribution2d import PiecewiseConstant2D
from torchrt.sampling.warps import square_to_uniform_sphere

__all__ = ["ENVMAP_EXTENSIONS", "ConstantEnvironment", "EnvironmentMap", "read_environment_image"]

#: File extensions :func:`read_environment_image` reads.
ENVMAP_EXTENSIONS = (".exr", ".hdr", ".pic")

# ---------------------------------------------------------------------------------------- image files
def _read_rgbe(path: Path) -> np.ndarray:
    """A Radiance RGBE file (flat or new-style run-length encoded) as (H,W,3) float32 RGB.

    Values are ``mantissa * 2^(exponent - 136)`` (Ward's ``rgbe.c``, as Mitsuba reads them);
    ``EXPOSURE`` header lines are ignored, as by Mitsuba.
    """
    data = path.read_bytes()
    if not data.startswith(b"#?"):
        raise ValueError(f"{path}: not a Radiance HDR file (no '#?' signature)")
    pos, fmt = 0, None
    while True:  # header lines up to a blank line
        end = data.find(b"\n", pos)
        if end < 0:
            raise ValueError(f"{path}: truncated Radiance HDR header")
        line = data[pos:end].strip()
        pos = end + 1
        if not line:
            break
        if line.startswith(b"FORMAT="):
            fmt = line[7:].decode("ascii", "replace")
    if fmt not in (None, "32-bit_rle_rgbe"):
        raise ValueError(f"{path}: Radiance HDR format {fmt!r} is not supported (only 32-bit_rle_rgbe)")
    end = data.find(b"\n", pos)
    tokens = data[pos : end if end >= 0 else len(data)].split()
    if len(tokens) != 4 or tokens[0] not in (b"-Y", b"+Y") or tokens[2] not in (b"+X", b"-X"):
        raise ValueError(f"{path}: unsupported Radiance HDR resolution line {b' '.join(tokens)!r} (want '-Y H +X W')")
    try:
        height, width = int(tokens[1]), int(tokens[3])
    except ValueError:
        raise ValueError(f"{path}: bad Radiance HDR resolution line {b' '.join(tokens)!r}") from None
    if height < 1 or width < 1:
        raise ValueError(f"{path}: empty Radiance HDR image ({width} x {height})")
    buf = np.frombuffer(data, dtype=np.uint8, offset=end + 1)
    out = np.zeros((height, width, 4), dtype=np.uint8)
    p, n = 0, len(buf)
    truncated = ValueError(f"{path}: truncated or corrupt Radiance HDR pixel data")
    for y in range(height):
        rle = 8 <= width < 0x8000 and p + 4 <= n and buf[p] == 2 and buf[p + 1] == 2 and buf[p + 2] < 128
        if not rle:  # the rest of the image is flat RGBE pixels (as in Ward's reader)
            need = (height - y) * width * 4
            if p + need > n:
                raise truncated
            out[y:] = buf[p : p + need].reshape(height - y, width, 4)
            break
        if (int(buf[p + 2]) << 8 | int(buf[p + 3])) != width:
            raise ValueError(f"{path}: Radiance HDR scanline width mismatch in row {y}")
        p += 4
        for c in range(4):
            x = 0
            while x < width:
                if p >= n:
                    raise truncated
                count = int(buf[p])
                p += 1
                if count > 128:  # a run of one byte
                    count -= 128
                    if x + count > width or p >= n:
                        raise truncated
                    out[y, x : x + count, c] = buf[p]
                    p += 1
                else:  # literal bytes
                    if count == 0 or x + count > width or p + count > n:
                        raise truncated
                    out[y, x : x + count, c] = buf[p : p + count]
                    p += count
                x += count
    e = out[..., 3].astype(np.int32)
    f = np.where(e > 0, np.ldexp(1.0, e - 136), 0.0)
    rgb = (out[..., :3] * f[..., None]).astype(np.float32)
    if tokens[0] == b"+Y":
        rgb = rgb[::-1]
    if tokens[2] == b"-X":
        rgb = rgb[:, ::-1]
    return np.ascontiguousarray(rgb)


def read_environment_image(path: str | Path) -> torch.Tensor:
    """Read a latitude-longitude radiance image as an (H,W,3) float32 tensor (row 0 at the top).

    ``.exr`` files need R, G, B channels (or a single channel, used as grey); ``.hdr`` / ``.pic``
    are Radiance RGBE files.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: an unsupported extension (the message lists :data:`ENVMAP_EXTENSIONS`), or a
            file that cannot be read as a radiance image.
    """
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in ENVMAP_EXTENSIONS:
        raise ValueError(
            f"{p}: unsupported environment map format {p.suffix!r}; supported: {', '.join(ENVMAP_EXTENSIONS)}"
        )
    if not p.is_file():
        raise FileNotFoundError(f"environment map not found: {p}")
    if ext != ".exr":
        return torch.from_numpy(_read_rgbe(p))
    from torchrt.io.exr import read_exr

    channels = read_exr(p)
    if "color" in channels:
        img = channels["color"][0]
    elif len(channels) == 1 and next(iter(channels.values())).shape[1] == 1:
        img = next(iter(channels.values()))[0].expand(3, -1, -1)
    else:
        raise ValueError(f"{p}: an environment map needs R, G, B channels; found {', '.join(channels)}")
    return img.permute(1, 2, 0).contiguous().float()


def _rotation(to_world: Any, dtype: torch.dtype, device: torch.device) -> torch.Tensor | None:
    """The 3x3 linear part of a (4,4) ``to_world`` (None: identity); it must be orthogonal."""
    if to_world is None:
        return None
    m = torch.as_tensor(to_world, dtype=torch.float64).detach().cpu()
    if m.shape != (4, 4) or not bool(torch.isfinite(m).all()):
        raise ValueError(f"to_world must be a finite (4,4) matrix, got shape {tuple(m.shape)}")
    r = m[:3, :3]
    if float((r.T @ r - torch.eye(3, dtype=torch.float64)).abs().max()) > 1e-5:
        raise ValueError("an environment's to_world must be a rotation (orthogonal; translation is ignored)")
    return r.to(device=device, dtype=dtype)


class EnvironmentMap:
    """An infinitely distant light with radiance from a latitude-longitude image (Mitsuba's ``envmap``).

    Args:
        image: (H,W,3) linear RGB radiance, row 0 at the top (``+y`` in the emitter's frame);
            ``H >= 2``. All outputs use its device and dtype.
        to_world: optional (4,4) emitter-to-world transform (rotation; translation is ignored).
        scale: radiance multiplier.

    Attributes:
        image, scale: as given; ``rotation`` the (3,3) linear part of ``to_world`` (or None).
        luminance: (H,W) float64 Rec. 709 luminance of each texel (RGB clamped at 0).
        distribution: the :class:`PiecewiseConstant2D` over the ``(H-1) x W`` cells between texel
            centres (row ``j`` spans ``theta`` in ``[pi j/(H-1), pi (j+1)/(H-1)]``, column ``i``
            spans ``u`` in ``[(i+0.5)/W, (i+1.5)/W]``).

    Example:
        >>> env = EnvironmentMap(torch.ones(4, 8, 3))
        >>> d = torch.tensor([[0.0, 0.0, 1.0]])
        >>> env.eval(d).tolist(), round(float(env.pdf(d)[0] * 4 * math.pi), 4)
        ([[1.0, 1.0, 1.0]], 1.0)
    """

    def __init__(self, image: torch.Tensor, to_world: Any = None, scale: float = 1.0) -> None:
        if not (
            isinstance(image, torch.Tensor) and image.is_floating_point() and image.ndim == 3 and image.shape[2] == 3
        ):
            raise ValueError(f"an environment map image must be a floating-point (H,W,3) tensor, got {image!r:.80}")
        h, w, _ = image.shape
        if h < 2 or w < 1:
            raise ValueError(f"an environment map needs at least 2 rows and 1 column, got {h} x {w}")
        if not bool(torch.isfinite(image).all()):
            raise ValueError("environment map radiance must be finite")
        self.image = image.detach()
        self.scale = float(scale)
        self.rotation = _rotation(to_world, image.dtype, image.device)
        # Texels with the first column repeated at the end (the periodic boundary), flattened.
        self._texels = torch.cat([self.image, self.image[:, :1]], 1).reshape(-1, 3)
        self.luminance = luminance(self.image.double().clamp(min=0))
        lum = torch.cat([self.luminance, self.luminance[:, :1]], 1)
        top = 0.5 * (lum[:-1, :-1] + lum[:-1, 1:])  # the bilinear luminance averaged over u, at each row
        bottom = 0.5 * (lum[1:, :-1] + lum[1:, 1:])
        theta = torch.arange(h, dtype=torch.float64, device=image.device) * (math.pi / (h - 1))
        t0, t1, dt = theta[:-1], theta[1:], math.pi / (h - 1)
        #: cos theta at the rows of texel centres, and the cos theta extent of each row of cells.
        self._cos = torch.cos(theta)
        self._dcos = (self._cos[:-1] - self._cos[1:]).clamp(min=1e-300)
        # Exact integrals of ((1 - t) top + t bottom) sin(theta) over a row, t = (theta - t0) / dt.
        w_bottom = ((torch.sin(t1) - torch.sin(t0)) / dt - torch.cos(t1)).clamp(min=0)
        w_top = (self._dcos - w_bottom).clamp(min=0)
        mass = top * w_top[:, None] + bottom * w_bottom[:, None]  # integral of luminance / (2 pi / W)
        self.distribution = PiecewiseConstant2D(mass)
        #: Integral of the (unscaled, clamped) luminance over the sphere.
        self._integral = float(mass.sum()) * 2 * math.pi / w

    # ------------------------------------------------------------------------------------ construction
    @classmethod
    def from_spec(
        cls,
        spec: Any,
        base_dir: str | Path | None = None,
        device: torch.device | str | None = None,
        dtype: torch.dtype = torch.float32,
    ) -> EnvironmentMap:
        """Build from an ``envmap`` :class:`~torchrt.scene.specs.EmitterSpec`.

        The spec holds ``filename`` (resolved against ``base_dir`` when relative), ``scale`` and
        ``to_world`` (a (4,4) tensor, a transform list as in scene files, or None).
        """
        if spec.type != "envmap":
            raise ValueError(f"EnvironmentMap.from_spec needs an 'envmap' emitter, got {spec.type!r}")
        params = spec.params
        file = Path(params["filename"])
        if not file.is_absolute() and base_dir is not None:
            file = Path(base_dir) / file
        to_world = params.get("to_world")
        if to_world is not None and not isinstance(to_world, torch.Tensor):
            from torchrt.scene.transforms import parse_transform

            to_world = parse_transform(to_world, "to_world")
        image = read_environment_image(file).to(device=device, dtype=dtype)
        return cls(image, to_world, float(params.get("scale", 1.0)))

    @property
    def resolution(self) -> tuple[int, int]:
        """``(H, W)`` of the image."""
        return (self.image.shape[0], self.image.shape[1])

    @property
    def texels(self) -> torch.Tensor:
        """(H (W+1), 3) the image with its first column repeated at the end (what the bilinear lookup reads)."""
        return self._texels

    @property
    def row_cosines(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(cos theta (H,), cos theta extent of each row of cells (H-1,))`` in float64."""
        return self._cos, self._dcos

    # ------------------------------------------------------------------------------------ mapping
    def _to_local(self, d: torch.Tensor) -> torch.Tensor:
        d = torch.nn.functional.normalize(d.to(self.image.dtype), dim=1)
        return d if self.rotation is None else d @ self.rotation  # R^-1 d = R^T d, as rows

    def _to_world(self, v: torch.Tensor) -> torch.Tensor:
        return v if self.rotation is None else v @ self.rotation.T

    @staticmethod
    def direction_to_uv(v: torch.Tensor) -> torch.Tensor:
        """(N,2) Mitsuba ``(u, v)`` of (N,3) unit directions in the emitter's frame (u in ``(-1/2, 1/2]``)."""
        u = torch.atan2(v[:, 0], -v[:, 2]) * (1 / (2 * math.pi))
        return torch.stack([u, torch.acos(v[:, 1].clamp(-1.0, 1.0)) * (1 / math.pi)], 1)

    @staticmethod
    def uv_to_direction(uv: torch.Tensor) -> torch.Tensor:
        """Inverse of :meth:`direction_to_uv`: ``(sin phi sin theta, cos theta, -cos phi sin theta)``."""
        phi, theta = uv[:, 0] * (2 * math.pi), uv[:, 1] * math.pi
        s = torch.sin(theta)
        return torch.stack([torch.sin(phi) * s, torch.cos(theta), -torch.cos(phi) * s], 1)

    # ------------------------------------------------------------------------------------ light interface
    def _lookup(self, d: torch.Tensor, radiance: bool, density: bool):
        """Bilinear radiance and/or pdf along world directions, sharing one cell lookup.

        ``eval > 0`` implies a lit texel at a corner of that cell, hence ``pdf > 0`` (exactly, even
        on cell edges).
        """
        h, w = self.resolution
        uv = self.direction_to_uv(self._to_local(d))
        u = uv[:, 0] - 0.5 / w
        x = (u - torch.floor(u)) * w
        y = uv[:, 1] * (h - 1)
        px = x.long().clamp(0, w - 1)
        py = y.long().clamp(0, h - 2)
        rad = pdf = None
        if radiance:
            fx, fy = (x - px)[:, None], (y - py)[:, None]
            i = py * (w + 1) + px
            t = self._texels
            top = (1 - fx) * t[i] + fx * t[i + 1]
            bottom = (1 - fx) * t[i + w + 1] + fx * t[i + w + 2]
            rad = ((1 - fy) * top + fy * bottom) * self.scale
        if density:
            # P(cell) / solid angle(cell), P(cell) = pdf_uv * cell area in [0,1]^2.
            p_cell = self.distribution.cell_pdf(py, px) / (w * (h - 1))
            pdf = (p_cell / ((2 * math.pi / w) * self._dcos[py])).to(self.image.dtype)
        return rad, pdf

    def eval(self, d: torch.Tensor) -> torch.Tensor:
        """(N,3) radiance arriving along escaping ray directions ``d`` (N,3) (world space)."""
        return self._lookup(d, True, False)[0]

    def pdf(self, wi: torch.Tensor) -> torch.Tensor:
        """(N,) density per unit solid angle with which :meth:`sample` picks world directions ``wi``."""
        return self._lookup(wi, False, True)[1]

    def eval_and_pdf(self, d: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(eval(d), pdf(d))`` with one direction-to-texel mapping (for escaping rays under MIS)."""
        return self._lookup(d, True, True)

    def sample(self, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(N,2) uniforms to ``(wi (N,3) world directions, radiance (N,3) = eval(wi), pdf (N,) = pdf(wi))``.

        A rounding at a cell edge may move ``wi`` into a neighbouring cell; ``pdf(wi)`` of that
        cell is returned (consistent with :meth:`pdf` for MIS), and lanes with pdf 0 have radiance 0.
        """
        w = self.resolution[1]
        row, col, fv, fu, _ = self.distribution.sample_cells(u.to(self.image.device))
        phi = (col + fu + 0.5) * (2 * math.pi / w)
        cos_t = (self._cos[row] - fv * self._dcos[row]).clamp(-1.0, 1.0)
        sin_t = torch.sqrt((1 - cos_t * cos_t).clamp(min=0))
        local = torch.stack([torch.sin(phi) * sin_t, cos_t, -torch.cos(phi) * sin_t], 1).to(self.image.dtype)
        wi = self._to_world(local)
        rad, pdf = self._lookup(wi, True, True)
        return wi, torch.where((pdf > 0)[:, None], rad, torch.zeros_like(rad)), pdf

    def power(self, scene_radius: float) -> float:
        """Luminance-weighted power through a disk of the scene's radius: ``pi r^2 scale * integral of L``."""
        return math.pi * float(scene_radius) ** 2 * self.scale * self._integral


class ConstantEnvironment:
    """Uniform radiance from every direction (Mitsuba's ``constant``); sampled uniformly over the sphere.

    Args:
        radiance: (3,) RGB radiance; outputs use its device and dtype.

    Example:
        >>> env = ConstantEnvironment(torch.tensor([1.0, 2.0, 3.0]))
        >>> wi, rad, pdf = env.sample(torch.tensor([[0.5, 0.5]]))
        >>> rad.tolist(), round(float(pdf[0] * 4 * math.pi), 6)
        ([[1.0, 2.0, 3.0]], 1.0)
    """

    def __init__(self, radiance: torch.Tensor) -> None:
        r = torch.as_tensor(radiance)
        r = r if r.is_floating_point() else r.float()
        if r.shape != (3,) or not bool(torch.isfinite(r).all()):
            raise ValueError(f"a constant environment needs finite (3,) radiance, got {radiance!r}")
        self.radiance = r.detach()
        self.luminance = float(luminance(r.double().clamp(min=0)))

    @classmethod
    def from_spec(
        cls,
        spec: Any,
        base_dir: str | Path | None = None,
        device: torch.device | str | None = None,
        dtype: torch.dtype = torch.float32,
    ) -> ConstantEnvironment:
        """Build from a ``constant`` :class:`~torchrt.scene.specs.EmitterSpec` (``radiance``)."""
        if spec.type != "constant":
            raise ValueError(f"ConstantEnvironment.from_spec needs a 'constant' emitter, got {spec.type!r}")
        return cls(torch.as_tensor(spec.params["radiance"]).to(device=device, dtype=dtype))

    def eval(self, d: torch.Tensor) -> torch.Tensor:
        """(N,3) radiance along (N,3) directions: the constant."""
        return self.radiance.expand(d.shape[0], 3).clone()

    def sample(self, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(N,2) uniforms to ``(wi, radiance, pdf = 1 / (4 pi))``."""
        wi = square_to_uniform_sphere(u.to(device=self.radiance.device, dtype=self.radiance.dtype))
        return wi, self.eval(wi), self.pdf(wi)

    def pdf(self, wi: torch.Tensor) -> torch.Tensor:
        """(N,) ``1 / (4 pi)`` per unit solid angle."""
        return torch.full((wi.shape[0],), 1 / (4 * math.pi), dtype=self.radiance.dtype, device=self.radiance.device)

    def eval_and_pdf(self, d: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(eval(d), pdf(d))``."""
        return self.eval(d), self.pdf(d)

    def power(self, scene_radius: float) -> float:
        """``pi r^2 * 4 pi * luminance``."""
        return math.pi * float(scene_radius) ** 2 * 4 * math.pi * self.luminance
