"""A property-based fuzz of every native entry point against its tensor reference.

Each native kernel has a tensor reference that computes the same result (the tests beside each kernel
hold them together on well-formed inputs). This module draws what those tests do not: random shapes
(sizes 0 and 1 included), a batch of 1 against a batch of B, mismatched heights, widths and channel
counts, non-contiguous inputs (transposed, strided slices, expanded, channels-last) and NaN, inf and
huge values, and asserts for every draw that

* nothing crashes (a segfault ends pytest, so every example is a few pixels, rays or lights);
* both paths return the same result, within the tolerances of the kernel's own tests
  (tests/denoise/test_native_kernels.py, tests/geometry/test_native.py,
  tests/lights/test_light_bvh_native.py), NaN in the same places; or
* both refuse: the native path with the reference's exception type, or with a ValueError from the
  Python checks in front of the kernel. A :class:`~torchrt.native.NativeError` (the C++ checks, the
  last line behind the Python ones) or a result where the reference refuses is a failure.

**The registry.** :data:`ENTRY_POINTS` lists one :class:`EntryPoint` per native function:

``name``
    the test id.
``inputs``
    a hypothesis strategy drawing one case: a dict of keyword arguments.
``native`` / ``reference``
    ``fn(case) -> result``: the entry point on the native path and on the tensor path (usually the
    same public function with the native kernels switched on or off, see :func:`_env`).
``compare``
    ``fn(native_result, reference_result, case)`` asserting agreement.
``available``
    whether the native path can run here (the library loaded).
``may_refuse``
    for direct calls of a wrapper with a narrower contract than the reference: a ValueError from the
    native path is then accepted even where the reference computes a result.

To fuzz a new kernel (the shading kernels, for instance), write an input strategy with the helpers
below (:func:`tensors` draws a tensor in a random layout with special values, :data:`SIZES` the
sizes, :func:`_faulty` a mismatched batch, height or width), the two runners and a comparison
(:func:`_close` for tensors), and append an ``EntryPoint`` to :data:`ENTRY_POINTS`;
:func:`test_entry_point` picks it up. Keep sizes tiny: hundreds of examples run per entry point.

**Where the paths differ by design**, the inputs stay inside the documented domain rather than the
comparison loosening: the denoisers' kernel clamps weight exponents above 0.5 (the reference does
not), which only a positive ``neg_inv_l`` could reach (it is ``-1 / (sigma_l sqrt(var) + eps)``
<= 0), so that input is drawn <= 0; the kernel flushes denormal products to zero (differences far
below the tolerances); outside an ``active`` mask the two paths may leave different pixels
untouched, so only active pixels are compared; the ray builders refuse non-finite boxes on both
paths (a NaN bound hides its subtree from the tensor traversal).

The default suite draws :data:`EXAMPLES` examples per entry point (deterministically: the same
examples on every run; 12 s for all of them on 2 cores); ``TORCHRT_FUZZ=N`` draws N random
ones instead, and the ``slow`` test :func:`test_entry_point_many` draws 400 per entry point.
``scripts/sanitize_native.py`` runs this module against AddressSanitizer and UBSan builds of the
libraries, which also catch an out-of-bounds read that happens to give the right answer.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest

hypothesis = pytest.importorskip("hypothesis")
import torch  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from denoise import native as dn_native  # noqa: E402
from denoise.filters import _B3_CENTER, _B3_TAPS, _luminance_terms  # noqa: E402
from denoise.guides import Guides, edge_aware_average, make_guides  # noqa: E402
from denoise.reprojection import reproject  # noqa: E402
from denoise.variance import spatial_variance  # noqa: E402
from torchrt import Scene  # noqa: E402
from torchrt.geometry import native as geo_native  # noqa: E402
from torchrt.geometry.bvh import build_bvh  # noqa: E402
from torchrt.lights.light_bvh import LightBounds, LightBVH  # noqa: E402
from torchrt.lights.light_bvh import native as lbvh_native  # noqa: E402
from torchrt.native import NativeError  # noqa: E402

Case = dict[str, Any]
F64 = torch.float64
NAN, INF = float("nan"), float("inf")

#: ``TORCHRT_FUZZ=N`` draws N random examples per entry point instead of the fixed default few.
SCALE = int(os.environ.get("TORCHRT_FUZZ", "0"))
#: Examples per entry point in the default suite.
EXAMPLES = 100


# ------------------------------------------------------------------------------------------ helpers
@contextlib.contextmanager
def _env(name: str, value: str) -> Iterator[None]:
    """Set an environment variable for the block (the native switches are read at every call)."""
    old = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = old


#: Image and batch sizes: 0 and 1 often, a few larger.
SIZES = st.sampled_from([1, 2, 3, 1, 2, 3, 4, 5, 6, 7, 0])  # hypothesis favours the first
#: Values that make kernels misbehave: NaN, infinities, signed zeros, huge and denormal numbers.
SPECIALS = (NAN, INF, -INF, 0.0, -0.0, 1e30, -1e30, 1e-40)
#: The special values of an input that is never positive.
NONPOSITIVE = (NAN, -INF, 0.0, -0.0, -1e30, -1e-40)
#: Memory layouts of a drawn tensor.
LAYOUTS = ("contiguous", "contiguous", "transposed", "strided", "expanded", "channels_last")


@st.composite
def tensors(
    draw: st.DrawFn,
    shape: tuple[int, ...],
    low: float = 0.0,
    high: float = 1.0,
    dtype: torch.dtype = torch.float32,
    specials: bool | tuple[float, ...] = True,
    layouts: tuple[str, ...] = LAYOUTS,
) -> torch.Tensor:
    """A tensor of ``shape`` with uniform values in ``[low, high)``, a few special values, in a drawn layout.

    ``specials``: True for :data:`SPECIALS`, False for none, or the special values of the input's domain.
    The values come from a generator seeded by the draw (hypothesis shrinks the seed, the number of
    special values and the layout, not every element).
    """
    gen = torch.Generator().manual_seed(draw(st.integers(0, 2**31 - 1)))
    v = low + (high - low) * torch.rand(shape, generator=gen, dtype=F64)
    pool = SPECIALS if specials is True else tuple(specials or ())
    if pool and v.numel():
        for _ in range(draw(st.sampled_from([0, 0, 0, 1, 2, 5]))):
            v.view(-1)[draw(st.integers(0, v.numel() - 1))] = draw(st.sampled_from(pool))
    v = v.to(dtype)
    layout = draw(st.sampled_from(layouts))
    if layout == "transposed" and v.ndim >= 2:
        return v.transpose(-1, -2).contiguous().transpose(-1, -2)
    if layout == "strided" and v.ndim >= 1:
        base = torch.zeros((*v.shape[:-1], 2 * v.shape[-1] + 1), dtype=dtype)
        base[..., 1::2] = v
        return base[..., 1::2]
    if layout == "expanded" and v.ndim >= 1 and v.shape[0] > 0:
        return v[:1].expand(v.shape)
    if layout == "channels_last" and v.ndim == 4:
        return v.contiguous(memory_format=torch.channels_last)
    return v


def _close(rtol: float, atol: float) -> Callable[[Any, Any], None]:
    """Compare (nested tuples of) tensors: same shapes and dtypes, NaN in the same places, within tolerance."""

    def check(a: Any, b: Any) -> None:
        if isinstance(a, tuple | list):
            assert isinstance(b, tuple | list) and len(a) == len(b)
            for x, y in zip(a, b, strict=True):
                check(x, y)
        elif isinstance(a, torch.Tensor):
            assert isinstance(b, torch.Tensor), (type(a), type(b))
            assert a.shape == b.shape, (a.shape, b.shape)
            torch.testing.assert_close(a, b, rtol=rtol, atol=atol, equal_nan=True)
        else:
            assert a == b, (a, b)

    return check


def _denoise_on(fn: Callable[[Case], Any]) -> Callable[[Case], Any]:
    def run(case: Case) -> Any:
        with _env("DENOISE_NATIVE", "1"):
            return fn(case)

    return run


def _denoise_off(fn: Callable[[Case], Any]) -> Callable[[Case], Any]:
    def run(case: Case) -> Any:
        with _env("DENOISE_NATIVE", "0"):
            return fn(case)

    return run


def _lights_on(fn: Callable[[Case], Any]) -> Callable[[Case], Any]:
    def run(case: Case) -> Any:
        with _env("TORCHRT_LIGHT_BVH_NATIVE", "1"):
            return fn(case)

    return run


def _lights_off(fn: Callable[[Case], Any]) -> Callable[[Case], Any]:
    def run(case: Case) -> Any:
        with _env("TORCHRT_LIGHT_BVH_NATIVE", "0"):
            return fn(case)

    return run


@dataclass(frozen=True)
class EntryPoint:
    """One native entry point with its tensor reference (see the module docstring)."""

    name: str
    inputs: st.SearchStrategy[Case]
    native: Callable[[Case], Any]
    reference: Callable[[Case], Any]
    compare: Callable[[Any, Any, Case], None]
    available: Callable[[], bool] = field(default=lambda: True)
    may_refuse: bool = False


# ------------------------------------------------------------------------------------- the denoisers
def _faulty(draw: st.DrawFn, b: int, h: int, w: int) -> tuple[int, int, int]:
    """A batch, height and width for a second input: mostly the same, sometimes 1, sometimes another."""
    kind = draw(st.sampled_from(["same"] * 6 + ["batch1", "batch", "height", "width"]))
    if kind == "batch1":
        return 1, h, w
    if kind == "batch":
        return b + 1, h, w
    if kind == "height":
        return b, h + draw(st.sampled_from([-1, 1])) if h else 1, w
    if kind == "width":
        return b, h, w + 1
    return b, h, w


@st.composite
def guide_inputs(draw: st.DrawFn) -> Case:
    """Depth (+inf background patches) and normals for :func:`denoise.guides.make_guides`."""
    b, h, w = draw(SIZES), draw(SIZES), draw(SIZES)
    nb, nh, nw = _faulty(draw, b, h, w)
    db = draw(st.sampled_from([b, b, b, 1]))
    depth = draw(tensors((db, 1, h, w), 0.5, 5.0))
    if depth.numel() and draw(st.booleans()):
        depth = depth.clone()
        depth[..., : max(1, h // 2), : max(1, w // 3)] = INF
    nc = draw(st.sampled_from([3, 3, 3, 3, 1]))
    normal = draw(tensors((nb, nc, nh, nw), -1.0, 1.0))
    return {"depth": depth, "normal": normal, "depth_eps": draw(st.sampled_from([1e-3, 1e-3, 0.0, 0.5]))}


def _make_guides(case: Case) -> tuple[torch.Tensor, ...]:
    g = make_guides(case["depth"], case["normal"], case["depth_eps"])
    return (g.depth, g.gradient, g.normal, g.label, g.depth_eps, g.slope_table())


def _guides_for(draw: st.DrawFn, b: int, h: int, w: int) -> Guides:
    """Guides of a frame from :func:`make_guides` on the tensor path, in drawn layouts."""
    depth = draw(tensors((b, 1, h, w), 0.5, 5.0))
    if depth.numel() and draw(st.booleans()):
        depth = depth.clone()
        depth[..., : max(1, h // 2), : max(1, w // 3)] = INF
    normal = draw(tensors((b, 3, h, w), -1.0, 1.0, specials=False))
    with _env("DENOISE_NATIVE", "0"):
        g = make_guides(depth.contiguous(), normal.contiguous())
    layout = draw(st.sampled_from(["contiguous", "contiguous", "transposed", "expanded"]))
    if layout == "transposed":
        return g.map(lambda t: t.transpose(-1, -2).contiguous().transpose(-1, -2))
    if layout == "expanded" and b == 1:
        return g.map(lambda t: t.expand(draw(st.sampled_from([1, 2])), *t.shape[1:]))
    return g


@st.composite
def edge_aware_inputs(draw: st.DrawFn) -> Case:
    """Everything :func:`denoise.guides.edge_aware_average` takes, shapes mostly consistent."""
    b, c, h, w = draw(SIZES), draw(st.sampled_from([1, 1, 2, 3, 0])), draw(SIZES), draw(SIZES)
    gb, gh, gw = _faulty(draw, b, h, w)
    guides = _guides_for(draw, gb, gh, gw)
    kind = draw(st.sampled_from(["b3", "box", "random", "none"]))
    if kind == "b3":
        taps, center = list(_B3_TAPS), _B3_CENTER
    elif kind == "box":
        r = draw(st.integers(1, 3))
        taps, center = [(ky, kx, 1.0) for ky in range(-r, r + 1) for kx in range(-r, r + 1) if ky or kx], 1.0
    elif kind == "random":
        tap = st.tuples(st.integers(-3, 3), st.integers(-3, 3), st.sampled_from([0.25, 1.0, 0.0625]))
        taps, center = [t for t in draw(st.lists(tap, min_size=1, max_size=6)) if t[0] or t[1]] or [(0, 1, 1.0)], 0.5
    else:
        taps, center = [], 1.0
    with_var = draw(st.booleans())
    with_lum = draw(st.sampled_from(["none", "none", "both", "lum only"]))
    vb, vh, vw = _faulty(draw, b, h, w) if draw(st.sampled_from([False] * 5 + [True])) else (b, h, w)
    case: Case = {
        "values": draw(tensors((b, c, h, w), 0.0, 1.0)),
        "guides": guides,
        "taps": taps,
        "center": center,
        "tap_stride": draw(st.sampled_from([1, 1, 2, 4])),
        "depth_scale": draw(st.sampled_from([1.0, 2.0, 0.0, 0.5])),
        "sigma_n": draw(st.sampled_from([128.0, 128.0, 1.0, 8.5])),
        "variance": draw(tensors((vb, 1, vh, vw), 0.0, 1.0)) if with_var else None,
        "lum": draw(tensors((b, 1, h, w), 0.0, 1.0)) if with_lum != "none" else None,
        # -1 / (sigma_l sqrt(var) + eps_l) <= 0: the kernel clamps exponents above 0.5, which no input of the
        # filters' own makes (a positive neg_inv_l would)
        "neg_inv_l": draw(tensors((b, 1, h, w), -4.0, 0.0, specials=NONPOSITIVE)) if with_lum == "both" else None,
    }
    if draw(st.sampled_from([False] * 3 + [True])):
        case["active"] = draw(tensors((h, w), 0.0, 1.0, specials=False)) < 0.4
    return case


def _edge_aware(case: Case) -> tuple[torch.Tensor, torch.Tensor | None]:
    return edge_aware_average(**case)


def _compare_edge_aware(a: Any, b: Any, case: Case) -> None:
    active = case.get("active")
    if active is not None:  # only active pixels are defined to agree (the others may be left as the input)
        a = tuple(None if x is None else x[..., active] for x in a)
        b = tuple(None if x is None else x[..., active] for x in b)
    _close(2e-5, 1e-6)(a[0], b[0])
    assert (a[1] is None) == (b[1] is None)
    if a[1] is not None:
        _close(2e-5, 1e-7)(a[1], b[1])


def _guides_direct(case: Case) -> tuple[torch.Tensor, ...]:
    return dn_native.guides_native(case["depth"], case["normal"], case["depth_eps"])


def _guides_reference(case: Case) -> tuple[torch.Tensor, ...]:
    return _make_guides(case)[:5]


def _edge_aware_direct(case: Case) -> tuple[torch.Tensor, torch.Tensor | None]:
    g = case["guides"]
    return dn_native.edge_aware_native(
        case["values"], g.depth, g.gradient, g.normal, g.label, g.depth_eps, case["taps"], case["center"],
        case["tap_stride"], case["depth_scale"], case["sigma_n"], case["variance"], case["lum"], case["neg_inv_l"],
        case.get("active"),
    )  # fmt: skip


@st.composite
def spatial_variance_inputs(draw: st.DrawFn) -> Case:
    """Moments and guides for :func:`denoise.variance.spatial_variance` (guides of batch 1, or other sizes)."""
    b, h, w = draw(SIZES), draw(SIZES), draw(SIZES)
    gb, gh, gw = _faulty(draw, b, h, w)
    return {
        "moments": draw(tensors((b, 2, h, w), 0.0, 1.0)),
        "guides": _guides_for(draw, gb, gh, gw),
        "radius": draw(st.sampled_from([1, 3, 0])),
    }


def _spatial_variance(case: Case) -> torch.Tensor:
    return spatial_variance(case["moments"], case["guides"], radius=case["radius"])


@st.composite
def luminance_inputs(draw: st.DrawFn) -> Case:
    """An illumination image and its variance for the a-trous luminance terms."""
    b, h, w = draw(SIZES), draw(SIZES), draw(SIZES)
    vb, vh, vw = _faulty(draw, b, h, w)
    return {
        "illumination": draw(tensors((b, draw(st.sampled_from([3, 3, 3, 1])), h, w), 0.0, 2.0)),
        "variance": draw(tensors((vb, 1, vh, vw), 0.0, 1.0)),
        "sigma_l": draw(st.sampled_from([4.0, 10.0])),
        "lum_eps": draw(st.sampled_from([1e-4, 1e-2])),
    }


def _luminance(case: Case) -> tuple[torch.Tensor, torch.Tensor]:
    return _luminance_terms(case["illumination"], case["variance"], case["sigma_l"], case["lum_eps"])


def _compare_luminance(a: Any, b: Any, case: Case) -> None:
    _close(1.3e-6, 1e-5)(a[0], b[0])
    _close(1e-5, 1e-6)(a[1], b[1])


def _luminance_direct(case: Case) -> tuple[torch.Tensor, torch.Tensor]:
    return dn_native.luminance_terms_native(case["illumination"], case["variance"], case["sigma_l"], case["lum_eps"])


@st.composite
def reprojection_inputs(draw: st.DrawFn) -> Case:
    """A history, the current and previous G-buffers and motion vectors (NaN, inf and huge motions too)."""
    b, c, h, w = draw(SIZES), draw(st.sampled_from([1, 1, 3, 0])), draw(SIZES), draw(SIZES)
    fault = draw(st.sampled_from([None] * 8 + ["history_len", "motion", "depth", "normal", "prev_depth",
                                              "prev_normal", "mesh_id"]))  # fmt: skip
    channels = {"history_len": 1, "motion": 2, "depth": 1, "normal": 3, "prev_depth": 1, "prev_normal": 3,
                "mesh_id": 1, "prev_mesh_id": 1}  # fmt: skip
    case: Case = {"history": draw(tensors((b, c, h, w), 0.0, 1.0))}
    ranges = {"history_len": (0, 8), "motion": (-2.5, 2.5), "depth": (1.0, 1.3), "normal": (0.8, 1.0),
              "prev_depth": (1.0, 1.3), "prev_normal": (0.8, 1.0), "mesh_id": (0, 2),
              "prev_mesh_id": (0, 2)}  # fmt: skip
    with_ids = draw(st.sampled_from(["none", "both", "both", "one"]))
    for name, ch in channels.items():
        if "mesh_id" in name and (with_ids == "none" or (with_ids == "one" and name == "prev_mesh_id")):
            case[name] = None
            continue
        shape = _faulty(draw, b, h, w) if name == fault else (b, h, w)
        lo, hi = ranges[name]
        x = draw(tensors((shape[0], ch, *shape[1:]), lo, hi))
        if "mesh_id" in name:
            x = x.nan_to_num(0.0, 0.0, 0.0).floor()
            x = x.long() if draw(st.booleans()) else x
        elif name in ("depth", "prev_depth") and x.numel() and draw(st.booleans()):
            x = x.clone()
            x[..., : max(1, shape[1] // 2), : max(1, shape[2] // 2)] = INF
        case[name] = x
    case["depth_threshold"] = draw(st.sampled_from([0.1, 0.1, 0.5, NAN]))
    case["normal_threshold"] = draw(st.sampled_from([0.9, 0.9, -1.0]))
    case["min_weight"] = draw(st.sampled_from([0.01, 0.01, 0.0, 0.7, NAN]))
    return case


def _reproject(case: Case) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    r = reproject(**case)
    return r.history, r.valid, r.history_len


def _reproject_direct(case: Case) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    names = ("history", "history_len", "motion", "depth", "normal", "prev_depth", "prev_normal", "mesh_id",
             "prev_mesh_id", "depth_threshold", "normal_threshold", "min_weight")  # fmt: skip
    return dn_native.reproject_native(*(case[k] for k in names))


def _compare_reprojection(a: Any, b: Any, case: Case) -> None:
    assert torch.equal(a[1], b[1])
    _close(1e-5, 1e-6)(a[0], b[0])
    _close(1e-5, 1e-5)(a[2], b[2])


# ------------------------------------------------------------------------------------ the ray kernel
@st.composite
def bvh_inputs(draw: st.DrawFn) -> Case:
    """Primitive boxes for the binary SAH builders (flat, inverted, NaN and infinite boxes too)."""
    p = draw(st.sampled_from([9, 1, 2, 3, 5, 9, 17, 40, 0]))
    lo = draw(tensors((p, 3), -2.0, 2.0))
    ext = draw(tensors((p, 3), 0.0, draw(st.sampled_from([0.0, 0.3, 1.0])), specials=False))
    if draw(st.sampled_from([False] * 4 + [True])):
        ext = -ext  # inverted boxes
    hi = lo + ext
    if draw(st.booleans()):
        hi = draw(tensors((p, 3), 0.0, 0.0, specials=True)) + hi
    return {
        "lo": lo,
        "hi": hi,
        "leaf_size": draw(st.sampled_from([1, 2, 4, 8, 16])),
        "bins": draw(st.sampled_from([2, 4, 16, 32])),
        "traversal_cost": draw(st.sampled_from([1.0, 1.0, 0.0, -1.0, NAN, INF])),
    }


def _build_native(case: Case) -> tuple[Any, ...]:
    bvh = geo_native.build_bvh_native(case["lo"], case["hi"], case["leaf_size"], case["bins"], case["traversal_cost"])
    return bvh.bounds, bvh.first, bvh.count, bvh.order, bvh.depth, bvh.leaf_size


def _build_tensor(case: Case) -> tuple[Any, ...]:
    bvh = build_bvh(case["lo"], case["hi"], case["leaf_size"], case["bins"], case["traversal_cost"])
    return bvh.bounds, bvh.first, bvh.count, bvh.order, bvh.depth, bvh.leaf_size


@st.composite
def ray_inputs(draw: st.DrawFn) -> Case:
    """A small scene (triangles and spheres, degenerate ones too) and a few rays with bounds."""
    gen = torch.Generator().manual_seed(draw(st.integers(0, 2**31 - 1)))
    n_tri, n_sph = draw(st.sampled_from([12, 1, 2, 5, 12, 0])), draw(st.sampled_from([0, 0, 1, 3]))
    v0 = torch.rand(n_tri, 3, generator=gen) * 4 - 2
    tri = torch.cat([v0[:, None], v0[:, None] + (torch.rand(n_tri, 2, 3, generator=gen) - 0.5) * 2], 1)
    if n_tri and draw(st.booleans()):
        tri[0, 2] = tri[0, 1]  # a degenerate triangle (left out of the tree)
    spheres = [(torch.rand(3, generator=gen) * 4 - 2, float(torch.rand(1, generator=gen)) * 0.5 + 0.05)
               for _ in range(n_sph)]  # fmt: skip
    n = draw(st.sampled_from([20, 1, 2, 7, 20, 0]))
    origins = draw(tensors((n, 3), -3.0, 3.0))
    directions = draw(tensors((n, 3), -1.0, 1.0))
    bound = st.one_of(
        st.sampled_from([0.0, 0.0, 1e-3, 0.5, NAN, INF, -INF, -1.0]),
        tensors((n,), 0.0, 0.2),
        tensors((n,), 0.0, 0.2),
    )  # fmt: skip
    t_min = draw(bound)
    if draw(st.sampled_from([False] * 9 + [True])):
        t_min = torch.zeros(2 if n == 1 else max(n - 1, 1))  # a wrong length
    t_max = draw(st.one_of(st.none(), st.sampled_from([INF, 3.0, NAN, 0.0]), tensors((n,), 0.5, 6.0)))
    return {"tri": tri, "spheres": spheres, "leaf_size": draw(st.sampled_from([1, 2, 4, 8])), "origins": origins,
            "directions": directions, "t_min": t_min, "t_max": t_max, "width": draw(st.sampled_from([2, 4, 8])),
            "interleave": draw(st.sampled_from([1, 4, 8])), "near_first": draw(st.booleans())}  # fmt: skip


def _scene(case: Case, accel: str) -> Scene:
    scene = Scene(leaf_size=case["leaf_size"], accel=accel)
    tri = case["tri"]
    if tri.shape[0]:
        scene.add_mesh(tri.reshape(-1, 3), torch.arange(3 * tri.shape[0]).reshape(-1, 3))
    for center, radius in case["spheres"]:
        scene.add_sphere(center, radius)
    return scene


def _rays(accel: str) -> Callable[[Case], Any]:
    def run(case: Case) -> Any:
        scene = _scene(case, accel)
        if accel == "native":  # every node width, rays in flight and visit order (none changes a result)
            acc = scene.build().native_accel
            kw = {k: case[k] for k in ("width", "interleave", "near_first")}
            scene._native = geo_native.NativeAccel(scene.bvh, acc.prims, acc.kind, acc.prim_id, **kw)
        o, d, t_min, t_max = case["origins"], case["directions"], case["t_min"], case["t_max"]
        hits = scene.trace(o, d, t_max, t_min=t_min)
        return hits.t, hits.prim_id, hits.uv, scene.occluded(o, d, t_max, t_min=t_min)

    return run


# -------------------------------------------------------------------------------------- the light BVH
@st.composite
def light_inputs(draw: st.DrawFn) -> Case:
    """A light BVH over points, spheres and triangles (some of zero power, some infinite lights) and queries."""
    gen = torch.Generator().manual_seed(draw(st.integers(0, 2**31 - 1)))
    k = draw(st.sampled_from([13, 1, 2, 3, 6, 13, 0]))
    n_inf = draw(st.sampled_from([0, 0, 1, 2]))
    pos = torch.rand(k, 3, generator=gen, dtype=F64) * 6
    power = torch.rand(k, generator=gen, dtype=F64) + 0.1
    if k > 1 and draw(st.booleans()):
        power[0] = 0.0
    ks, kp = k // 3, k // 3
    kt = k - ks - kp
    off = (torch.rand(kt, 2, 3, generator=gen, dtype=F64) - 0.5) * 0.6
    v0 = pos[ks + kp :]
    parts = [
        LightBounds.spheres(pos[:ks], 0.05 + 0.2 * torch.rand(ks, generator=gen, dtype=F64), power[:ks]),
        LightBounds.points(pos[ks : ks + kp], power[ks : ks + kp]),
        LightBounds.triangles(v0, v0 + off[:, 0], v0 + off[:, 1], power[ks + kp :],
                              two_sided=torch.arange(kt) % 2 == 0),
    ]
    if n_inf:
        parts.append(LightBounds.infinite_lights(torch.ones(n_inf, dtype=F64)))
    bvh = LightBVH.build(LightBounds.cat(*parts))
    n = draw(st.sampled_from([8, 1, 3, 8, 0]))
    dt = draw(st.sampled_from([F64, F64, torch.float32]))
    p = draw(tensors((n, 3), -1.0, 7.0, dtype=dt))
    normal = draw(st.one_of(st.none(), tensors((n, 3), -1.0, 1.0, dtype=dt)))
    if normal is not None and n and draw(st.booleans()):
        normal = normal.clone()
        normal[::2] = 0.0  # no normal
    u_low, u_high = draw(st.sampled_from([(0.0, 1.0), (0.0, 1.0), (-0.5, 1.5)]))
    m = draw(st.sampled_from([1, 2, 4, 8, 8, 33, 64, 65]))
    return {
        "bvh": bvh,
        "p": p,
        "n": normal,
        "u": draw(tensors((n,), u_low, u_high, dtype=F64)),
        "u2": draw(tensors((n, m), u_low, u_high, dtype=F64)),
        "light": draw(tensors((n,), -2.0, bvh.num_lights + 2.0, specials=False)).floor().long(),
        "threshold": draw(st.sampled_from([0.0, 0.3, 0.9, 1.0, NAN])),
        "m": m,
    }


def _light_sample(c: Case) -> Any:
    return c["bvh"].sample(c["p"], c["n"], c["u"])


def _light_pmf(c: Case) -> Any:
    return c["bvh"].pmf(c["p"], c["n"], c["light"])


def _light_split_cut(c: Case) -> Any:
    return c["bvh"].split_cut(c["p"], c["n"], c["threshold"], c["m"])


def _light_sample_split(c: Case) -> Any:
    return c["bvh"].sample_split(c["p"], c["n"], c["u2"], c["threshold"], c["m"])


def _light_split_pmf(c: Case) -> Any:
    return c["bvh"].split_pmf(c["p"], c["n"], c["light"], c["threshold"], c["m"])


def _descend_native(c: Case) -> Any:
    return lbvh_native.descend(c["bvh"], c["node"], c["p"], c["n"] if c["n"] is not None else 0 * c["p"], c["u"])


def _descend_tensor(c: Case) -> Any:
    p = c["p"].double()
    n = c["n"].double() if c["n"] is not None else torch.zeros_like(p)
    with _env("TORCHRT_LIGHT_BVH_NATIVE", "0"):
        return c["bvh"]._descend(c["node"], p, n, c["u"])


def _leaf_pmf_native(c: Case) -> Any:
    return lbvh_native.leaf_pmf(c["bvh"], c["node"], c["p"], c["n"] if c["n"] is not None else 0 * c["p"])


def _leaf_pmf_tensor(c: Case) -> Any:
    p = c["p"].double()
    n = c["n"].double() if c["n"] is not None else torch.zeros_like(p)
    return LightBVH._walk_up(c["bvh"], c["node"], p, n)


@st.composite
def light_node_inputs(draw: st.DrawFn) -> Case:
    """:func:`light_inputs` with node indices of the tree (some out of range) for the wrappers' own checks."""
    case = draw(light_inputs())
    n, m = case["p"].shape[0], case["bvh"].num_nodes
    rows = draw(st.sampled_from([n, n, n, n + 1]))
    if m and draw(st.sampled_from([True] * 5 + [False])):
        node = draw(tensors((rows,), 0, m, specials=False)).floor().long().clamp(max=m - 1)
    else:
        node = draw(tensors((rows,), -2, m + 2, specials=False)).floor().long()
    return {**case, "node": node}


def _exact_or_close(a: Any, b: Any, case: Case) -> None:
    """Integer tensors equal; float64 ones within float64 rounding (rtol 1e-12), NaN in the same places."""
    a, b = (a if isinstance(a, tuple) else (a,)), (b if isinstance(b, tuple) else (b,))
    for x, y in zip(a, b, strict=True):
        if x.is_floating_point():
            _close(1e-12, 0.0)(x, y)
        else:
            assert torch.equal(x, y), (x, y)


def _exact(a: Any, b: Any, case: Case) -> None:
    _close(0.0, 0.0)(a, b)


def _denoise_available() -> bool:
    return dn_native.available()


def _kernels_available() -> bool:
    return geo_native.available()


# ------------------------------------------------------------------------------------------ registry
ENTRY_POINTS: list[EntryPoint] = [
    EntryPoint("denoise.make_guides", guide_inputs(), _denoise_on(_make_guides), _denoise_off(_make_guides),
               lambda a, b, c: _close(1e-6, 1e-7)(a, b), _denoise_available),
    EntryPoint("denoise.edge_aware_average", edge_aware_inputs(), _denoise_on(_edge_aware),
               _denoise_off(_edge_aware), _compare_edge_aware, _denoise_available),
    EntryPoint("denoise.spatial_variance", spatial_variance_inputs(), _denoise_on(_spatial_variance),
               _denoise_off(_spatial_variance), lambda a, b, c: _close(2e-5, 2e-5)(a, b), _denoise_available),
    EntryPoint("denoise.luminance_terms", luminance_inputs(), _denoise_on(_luminance), _denoise_off(_luminance),
               _compare_luminance, _denoise_available),
    EntryPoint("denoise.luminance_terms_native", luminance_inputs(), _luminance_direct, _denoise_off(_luminance),
               _compare_luminance, _denoise_available, may_refuse=True),
    EntryPoint("denoise.reproject", reprojection_inputs(), _denoise_on(_reproject), _denoise_off(_reproject),
               _compare_reprojection, _denoise_available),
    # the wrappers called directly: their own checks refuse what the callers above would expand or route
    EntryPoint("denoise.guides_native", guide_inputs(), _guides_direct, _denoise_off(_guides_reference),
               lambda a, b, c: _close(1e-6, 1e-7)(a, b), _denoise_available, may_refuse=True),
    EntryPoint("denoise.edge_aware_native", edge_aware_inputs(), _edge_aware_direct, _denoise_off(_edge_aware),
               _compare_edge_aware, _denoise_available, may_refuse=True),
    EntryPoint("denoise.reproject_native", reprojection_inputs(), _reproject_direct, _denoise_off(_reproject),
               _compare_reprojection, _denoise_available, may_refuse=True),
    EntryPoint("geometry.build_bvh", bvh_inputs(), _build_native, _build_tensor, _exact, _kernels_available),
    EntryPoint("geometry.trace_and_occluded", ray_inputs(), _rays("native"), _rays("tensor"), _exact,
               _kernels_available),
    EntryPoint("lights.sample", light_inputs(), _lights_on(_light_sample), _lights_off(_light_sample),
               _exact_or_close, _kernels_available),
    EntryPoint("lights.pmf", light_inputs(), _lights_on(_light_pmf), _lights_off(_light_pmf), _exact_or_close,
               _kernels_available),
    EntryPoint("lights.split_cut", light_inputs(), _lights_on(_light_split_cut), _lights_off(_light_split_cut),
               _exact_or_close, _kernels_available),
    EntryPoint("lights.sample_split", light_inputs(), _lights_on(_light_sample_split),
               _lights_off(_light_sample_split), _exact_or_close, _kernels_available),
    EntryPoint("lights.split_pmf", light_inputs(), _lights_on(_light_split_pmf), _lights_off(_light_split_pmf),
               _exact_or_close, _kernels_available),
    EntryPoint("lights.descend_native", light_node_inputs(), _descend_native, _descend_tensor, _exact_or_close,
               _kernels_available, may_refuse=True),
    EntryPoint("lights.leaf_pmf_native", light_node_inputs(), _leaf_pmf_native, _leaf_pmf_tensor, _exact_or_close,
               _kernels_available, may_refuse=True),
]  # fmt: skip


# ----------------------------------------------------------------------------------------- the rule
def _outcome(fn: Callable[[Case], Any], case: Case) -> tuple[Any, BaseException | None]:
    try:
        return fn(case), None
    except Exception as exc:  # every exception is an outcome to compare
        return None, exc


def check_entry_point(entry: EntryPoint, case: Case) -> None:
    """The fuzz's rule for one case: the same result, or a refusal the reference shares (module docstring)."""
    ref, ref_exc = _outcome(entry.reference, case)
    got, exc = _outcome(entry.native, case)
    if isinstance(exc, NativeError) or (exc is not None and "denoise native kernel" in str(exc)):
        raise AssertionError(f"{entry.name}: the C++ checks caught what the Python checks let through: {exc}")
    if exc is not None:
        if ref_exc is not None and (type(exc) is type(ref_exc) or isinstance(exc, ValueError)):
            return
        if ref_exc is None and entry.may_refuse and isinstance(exc, ValueError):
            return
        raise AssertionError(f"{entry.name}: native raised {exc!r}, the reference " +
                             (f"raised {ref_exc!r}" if ref_exc else "returned a result")) from exc  # fmt: skip
    if ref_exc is not None:
        raise AssertionError(f"{entry.name}: the reference raised {ref_exc!r}, native returned a result") from ref_exc
    entry.compare(got, ref, case)


def _settings(examples: int) -> settings:
    return settings(max_examples=SCALE or examples, deadline=None, derandomize=not SCALE, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])  # fmt: skip


@pytest.mark.parametrize("entry", ENTRY_POINTS, ids=lambda e: e.name)
@_settings(EXAMPLES)
@given(data=st.data())
def test_entry_point(entry: EntryPoint, data: st.DataObject) -> None:
    if not entry.available():
        pytest.skip("the native library is unavailable: the tensor code is all there is")
    check_entry_point(entry, data.draw(entry.inputs, label="case"))


@pytest.mark.slow
@pytest.mark.parametrize("entry", ENTRY_POINTS, ids=lambda e: e.name)
@_settings(400)
@given(data=st.data())
def test_entry_point_many(entry: EntryPoint, data: st.DataObject) -> None:
    if not entry.available():
        pytest.skip("the native library is unavailable: the tensor code is all there is")
    check_entry_point(entry, data.draw(entry.inputs, label="case"))


def test_the_registry_covers_every_native_module() -> None:
    """Each module with native entry points has at least one entry here (add yours to ENTRY_POINTS)."""
    prefixes = {e.name.split(".")[0] for e in ENTRY_POINTS}
    assert {"denoise", "geometry", "lights"} <= prefixes
    assert len({e.name for e in ENTRY_POINTS}) == len(ENTRY_POINTS), "entry point names are test ids: keep them unique"
