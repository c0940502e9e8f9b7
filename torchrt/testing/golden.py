"""Golden renders: small fixed-seed images that every change of the code must reproduce.

They pin down what the renderer computes while its code moves. Each case is a scene and the
arguments of one render; :func:`render_case` renders it and ``scripts/make_golden.py`` stores the
results in ``tests/data/golden/`` (EXR, every channel in float32). Regenerate them only for a
change that is meant to alter images, and say so in the commit.

**How a render is compared** (:func:`compare`). Bit for bit, a golden image is a property of
one machine, not of the code: rounding differs between CPUs (the stored images come from an
Intel machine; on an AMD EPYC 30-553 values per image differ) and between torch's kernels for
each ISA (``ATEN_CPU_CAPABILITY=avx512``, ``avx2``, ``default``). So each channel is compared at
the tolerance of :data:`TOLERANCES`: a value passes when

    ``|got - want| <= rtol * |want| + atol * scale``,  ``scale = max(1, max |want|)``

with ``scale`` the largest finite magnitude of that channel in the stored image (at least 1),
so that ``atol`` absorbs the rounding of values that cancel to near zero (a variance of a
constant pixel, a motion vector of a static camera) in the units of the channel's peak. NaN
and inf must sit at the same places with the same values; ``spp`` and ``mesh_id`` (counts and
ids, decisions rather than rounding) must be equal. Each tolerance leaves 4 times the largest
difference measured between the stored Intel images and an AMD EPYC (Zen 4) under each of the
three ``ATEN_CPU_CAPABILITY`` settings, and between those settings on one machine
(docs/troubleshooting.md, "Test switches", has the numbers); a 0.1% change of one material's
colour, or another seed, fails it (tests/test_golden.py).

``TORCHRT_GOLDEN_EXACT=1`` compares bit for bit instead (NaN at the same places): the check for
a refactor that must keep every bit, run on the machine that wrote the images
(``scripts/make_golden.py`` there first, then the change, then the tests).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import torch

__all__ = [
    "EXACT_ENV",
    "GOLDEN_CASES",
    "TOLERANCES",
    "ChannelDiff",
    "GoldenCase",
    "Tolerance",
    "compare",
    "compare_channel",
    "exact_requested",
    "render_case",
]

ROOT = Path(__file__).resolve().parents[2]
#: Set to ``1`` for a bit-exact comparison (a refactor on the machine that wrote the images).
EXACT_ENV = "TORCHRT_GOLDEN_EXACT"


@dataclass(frozen=True)
class Tolerance:
    """How far a channel may move: ``|got - want| <= rtol * |want| + atol * scale``.

    Attributes:
        rtol: relative to the stored value.
        atol: relative to the channel's scale, ``max(1, largest finite |want| of the channel)``.
    """

    rtol: float
    atol: float

    @property
    def exact(self) -> bool:
        """Whether this is the bit-exact comparison."""
        return self.rtol == 0.0 and self.atol == 0.0


EXACT = Tolerance(0.0, 0.0)
#: Per channel: the tightest (rtol, atol) on a 1-2-5 grid that leaves 4 times the largest difference
#: measured between the stored images, an AMD EPYC with each ATEN_CPU_CAPABILITY, and those
#: settings against each other (docs/troubleshooting.md, "Test switches", has the numbers).
TOLERANCES: dict[str, Tolerance] = {
    # Radiance and its statistics: float32 samples through torch's kernels, summed in float64.
    "color": Tolerance(1e-4, 2e-7),
    "albedo": Tolerance(1e-4, 2e-7),
    "moments": Tolerance(1e-4, 2e-7),
    "variance": Tolerance(2e-4, 2e-7),
    # variance / mean^2 in [0, 1]: dark pixels amplify the rounding of both.
    "relative_variance": Tolerance(5e-4, 2e-7),
    # The first hit: the native kernel (no FMA: -ffp-contract=off) and torch's interpolation.
    "normal": Tolerance(1e-6, 1e-7),
    "position": Tolerance(1e-6, 1e-7),
    "depth": Tolerance(1e-6, 1e-7),
    "emission": Tolerance(1e-6, 1e-7),
    # Pixels; a static camera's vectors are rounding noise around 0 (about 1e-15).
    "motion": Tolerance(1e-6, 1e-7),
    # Counts and ids: decisions, not rounding.
    "spp": EXACT,
    "mesh_id": EXACT,
    "nonfinite": EXACT,
}


def exact_requested() -> bool:
    """Whether ``TORCHRT_GOLDEN_EXACT`` asks for the bit-exact comparison."""
    return os.environ.get(EXACT_ENV, "0").strip().lower() not in ("", "0", "false", "no")


@dataclass(frozen=True)
class ChannelDiff:
    """How one channel of a render compares with its stored image.

    Attributes:
        name: the channel.
        tolerance: what it was compared at.
        scale: the scale ``atol`` multiplies.
        count: values out of tolerance, NaN and inf mismatches included.
        total: values in the channel.
        nonfinite: values where one side is NaN or inf and the other is not the same.
        ratio: the largest ``|got - want| / allowed`` over the finite values: how much of the
            tolerance the render uses (above 1 fails; inf where a difference meets a zero tolerance).
        worst: index of the value furthest out of tolerance (a NaN or inf mismatch first; the
            largest ``ratio`` otherwise); None when the channel is equal.
        got, want, allowed: the values there and the tolerance at that value.
    """

    name: str
    tolerance: Tolerance
    scale: float
    count: int
    total: int
    nonfinite: int
    ratio: float
    worst: tuple[int, ...] | None = None
    got: float = 0.0
    want: float = 0.0
    allowed: float = 0.0

    @property
    def ok(self) -> bool:
        """Whether every value is within the tolerance."""
        return self.count == 0

    def message(self) -> str:
        """One line that says what failed, for an assertion."""
        tol = self.tolerance
        how = "bit for bit" if tol.exact else f"rtol {tol.rtol:g}, atol {tol.atol:g} x scale {self.scale:.4g}"
        text = f"channel {self.name!r}: {self.count} of {self.total} values out of tolerance ({how})"
        if self.nonfinite:
            text += f", {self.nonfinite} of them NaN or inf against another value"
        if self.worst is not None:
            where = dict(zip("bcyx", self.worst, strict=True)) if len(self.worst) == 4 else list(self.worst)
            text += f"; worst at {where}: got {self.got!r}, want {self.want!r}"
            if math.isfinite(self.got) and math.isfinite(self.want):
                text += f", |diff| {abs(self.got - self.want):.3g} against allowed {self.allowed:.3g}"
        return text


def compare_channel(name: str, got: torch.Tensor, want: torch.Tensor, tolerance: Tolerance) -> ChannelDiff:
    """Compare one channel (any shape; (1,C,H,W) for a render) at ``tolerance``.

    NaN must meet NaN and inf the same inf; finite values follow :class:`Tolerance`. Computed in
    float64 from the stored float32 values, so the comparison adds no rounding of its own.
    """
    g = got.detach().to("cpu", torch.float64)
    w = want.detach().to("cpu", torch.float64)
    if g.shape != w.shape:
        raise ValueError(f"channel {name!r}: shape {list(g.shape)} against the stored {list(w.shape)}")
    both = torch.isfinite(w) & torch.isfinite(g)
    nonfinite = ~both & ~((torch.isnan(g) & torch.isnan(w)) | (torch.isinf(w) & (g == w)))
    finite_w = w[torch.isfinite(w)]
    scale = max(1.0, float(finite_w.abs().max())) if finite_w.numel() else 1.0
    zero = torch.zeros_like(w)
    diff = torch.where(both, g - w, zero).abs()
    allowed = tolerance.rtol * torch.where(both, w, zero).abs() + tolerance.atol * scale
    excess = torch.where(diff > 0, diff / allowed, zero)  # diff > 0 with allowed == 0: inf
    count = int((excess > 1).sum()) + int(nonfinite.sum())
    ratio = float(excess.max()) if excess.numel() else 0.0
    result = ChannelDiff(name, tolerance, scale, count, g.numel(), int(nonfinite.sum()), ratio)
    if not count and ratio == 0.0:
        return result
    score = diff if tolerance.exact else excess  # bit for bit: the largest difference
    flat = int(torch.where(nonfinite, math.inf, score).flatten().argmax())
    worst = tuple(int(i) for i in torch.unravel_index(torch.tensor(flat), g.shape))
    return replace(
        result, worst=worst, got=float(g.flatten()[flat]), want=float(w.flatten()[flat]),
        allowed=float(allowed.flatten()[flat]),
    )  # fmt: skip


def compare(
    got: Mapping[str, torch.Tensor], want: Mapping[str, torch.Tensor], *, exact: bool | None = None
) -> list[ChannelDiff]:
    """Compare a render with its stored image, channel by channel (see the module docstring).

    Args:
        got: channel name to tensor (a render).
        want: channel name to tensor (the stored image).
        exact: bit for bit in every channel; None reads ``TORCHRT_GOLDEN_EXACT``.

    Returns:
        One :class:`ChannelDiff` per stored channel, in the stored order.

    Raises:
        ValueError: when the sets of channels differ.
    """
    if sorted(got) != sorted(want):
        raise ValueError(f"the set of channels changed: got {sorted(got)}, stored {sorted(want)}")
    exact = exact_requested() if exact is None else exact
    missing = [name for name in want if name not in TOLERANCES]
    if missing and not exact:
        raise ValueError(f"no golden tolerance for channel(s) {missing}; add them to TOLERANCES")
    return [compare_channel(name, got[name], want[name], EXACT if exact else TOLERANCES[name]) for name in want]


@dataclass(frozen=True)
class GoldenCase:
    """One golden render: ``scene()`` makes the scene, ``kwargs`` go to the render call.

    Attributes:
        name: file stem in ``tests/data/golden``.
        scene: builds the scene (a fresh one each call).
        kwargs: arguments of :func:`torchrt.render`.
        blocks: render through ``render_samples`` in blocks of this many samples and merge them
            (0: one ``render`` call).
    """

    name: str
    scene: Callable[[], Any]
    kwargs: dict[str, Any] = field(default_factory=dict)
    blocks: int = 0


def _file(name: str, res: tuple[int, int] = (24, 18), frame: int = 0) -> Callable[[], Any]:
    def make() -> Any:
        from torchrt.scene import load_scene

        return load_scene(ROOT / "scenes" / name, resolution=list(res), frame=frame)

    return make


def _builtin(name: str, res: tuple[int, int] = (24, 18), **extra: Any) -> Callable[[], Any]:
    def make() -> Any:
        from torchrt.scene.builtin import load_builtin

        return load_builtin(name, resolution=res, **extra)

    return make


GOLDEN_CASES: tuple[GoldenCase, ...] = (
    GoldenCase("cornell_path_sobol", _file("cornell_box.xml"), {"spp": 4, "sampler": "sobol", "max_depth": 6}),
    GoldenCase("cornell_direct_light_only", _file("cornell_box.json"),
               {"spp": 2, "integrator": "direct", "strategy": "light", "sampler": "independent"}),
    GoldenCase("spheres_bvh_area", _builtin("two_sphere_lights"),
               {"spp": 3, "light_sampler": "bvh", "sphere_sampling": "area", "seed": 5, "sampler": "independent"}),
    GoldenCase("many_lights_bvh", _builtin("many_lights", count=64), {"spp": 2, "light_sampler": "bvh",
                                                                      "sampler": "pmj02"}),
    GoldenCase("envmap_materials", _file("validation/envmap_materials.xml"), {"spp": 2, "sampler": "zsobol"}),
    GoldenCase("ao_bunny", _file("ao_bunny.json"), {"spp": 4, "integrator": "ao", "sampler": "halton"}),
    GoldenCase("eyelight_bunny", _file("ao_bunny.json"),
               {"spp": 1, "integrator": "eyelight", "sampler": "independent"}),
    GoldenCase("mirror_clamp_indirect", _file("mirror_sphere_small_light.json"),
               {"spp": 4, "clamp": 3.0, "clamp_indirect_only": True, "hide_emitters": "specular",
                "sampler": "independent"}),
    GoldenCase("mirror_decoro", _file("mirror_sphere_small_light.json"),
               {"spp": 8, "outliers": "decoro", "sampler": "independent"}),
    GoldenCase("mirror_zirr_regularized", _file("mirror_sphere_small_light.json"),
               {"spp": 8, "outliers": "zirr", "regularize": 0.3, "sampler": "independent"}),
    GoldenCase("glossy_adaptive_quality", _file("glossy_envmap.json"),
               {"spp": 4, "adaptive": "quality", "sampler": "stratified"}),
    GoldenCase("glossy_adaptive_budget", _file("glossy_envmap.json"),
               {"spp": 6, "adaptive": "budget", "sampler": "independent"}),
    GoldenCase("animated_frame_3", _file("animated_room.json", frame=3),
               {"spp": 2, "frame": 3, "sampler": "independent"}),
    GoldenCase("cornell_blocks", _file("cornell_box.xml"), {"spp": 6, "sampler": "sobol"}, blocks=2),
)  # fmt: skip


def render_case(case: GoldenCase) -> dict[str, Any]:
    """Render one golden case; channel name to (1,C,H,W) tensor."""
    from torchrt.rendering import merge_samples, render, render_samples

    scene = case.scene()
    if case.blocks:
        spp = int(case.kwargs["spp"])
        parts = [render_samples(scene, s, min(spp, s + case.blocks), **case.kwargs) for s in range(0, spp, case.blocks)]
        out = merge_samples(scene, parts, **case.kwargs)
    else:
        out = render(scene, **case.kwargs)
    return dict(out.items())
