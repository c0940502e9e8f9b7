"""What every lesson shares: the result row, torchrt-made references cached as EXR, and measuring helpers.

"Variance" is the image's mean per-pixel squared error against the reference, as in the talk;
"mean error" is the mean absolute per-pixel error.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from torchrt.keys import describe, digest, file_digest
from torchrt.rendering import render
from torchrt.scene.builtin import SCENES_DIR, load_builtin

__all__ = [
    "DEFAULT_CACHE", "LIGHT_OPTIONS", "LessonResult", "ao_image", "ao_setup", "image", "light_setup",
    "loglog_slope", "mse", "reference", "render_full", "tonemapped_relmse", "variance_over_seeds",
]  # fmt: skip


DEFAULT_CACHE = Path.home() / ".cache" / "torchrt" / "references"


@dataclass
class LessonResult:
    """One row of the reproduction table."""

    lesson: str
    scene: str
    seed_figure: str
    torchrt_figure: str
    agrees: bool
    numbers: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0
    rays: int = 0
    note: str = ""


def reference(
    scene: str,
    resolution: tuple[int, int],
    spp: int,
    cache_dir: Path | None,
    integrator: str = "ao",
    scene_options: dict[str, object] | None = None,
    **options: object,
) -> torch.Tensor:
    """A converged reference image (1,3,H,W) rendered by torchrt (Sobol, seed 12345), cached as EXR.

    Args:
        scene: a built-in scene name.
        resolution: (width, height).
        spp: reference samples per pixel.
        cache_dir: cache folder (default ``~/.cache/torchrt/references``).
        integrator: ``"ao"`` (default), ``"direct"`` or ``"path"``.
        scene_options: overrides for :func:`~torchrt.scene.builtin.load_builtin` (e.g. ``count``).
        **options: integrator options.
    """
    scene_options = scene_options or {}
    fields = {"scene": scene, "res": resolution, "spp": spp, **{k: str(v) for k, v in options.items()}}
    file = SCENES_DIR / f"{scene}.json"
    if file.is_file():  # an edited scene file must not be served a reference of its old self
        fields["file"] = file_digest(file)
    if integrator != "ao":
        fields |= {"integrator": integrator, **{f"scene.{k}": str(v) for k, v in scene_options.items()}}
    key = describe("study reference", fields)
    name = digest("study reference", fields)
    path = Path(cache_dir or DEFAULT_CACHE) / f"{scene}-{name}.exr"
    if path.is_file():
        from torchrt.io.exr import read_exr

        return read_exr(path)["color"]
    img = render(load_builtin(scene, resolution=resolution, **scene_options), spp=spp, integrator=integrator,
                 sampler="sobol", seed=12345, **options)["color"]  # fmt: skip
    from torchrt.io.exr import write_exr

    write_exr(path, {"color": img}, metadata={"key": key})
    return img


def ao_image(scene: str, res: tuple[int, int], spp: int, sampler: str, seed: int, **options: object) -> torch.Tensor:
    """The (1,3,H,W) colour of an ``ao`` render of a built-in scene."""
    return render(load_builtin(scene, resolution=res), spp=spp, integrator="ao", sampler=sampler, seed=seed,
                  **options)["color"]  # fmt: skip


def image(
    scene: str, res: tuple[int, int], spp: int, sampler: str, seed: int, integrator: str,
    scene_options: dict[str, object] | None = None, **options: object,
) -> torch.Tensor:  # fmt: skip
    """The (1,3,H,W) colour of a render of a built-in scene with ``integrator``."""
    return render(load_builtin(scene, resolution=res, **(scene_options or {})), spp=spp, integrator=integrator,
                  sampler=sampler, seed=seed, **options)["color"]  # fmt: skip


def variance_over_seeds(
    scene: str, res: tuple[int, int], spp: int, seeds: int, ref: torch.Tensor, integrator: str,
    sampler: str = "independent", base_seed: int = 0, **options: object,
) -> float:  # fmt: skip
    """Mean squared error against ``ref`` averaged over ``seeds`` renders."""
    imgs = (image(scene, res, spp, sampler, base_seed + s, integrator, **options) for s in range(seeds))
    return sum(mse(i, ref) for i in imgs) / seeds


def timed_variance_over_seeds(
    scene: str, res: tuple[int, int], spp: int, seeds: int, ref: torch.Tensor, integrator: str,
    sampler: str = "independent", base_seed: int = 0, scene_options: dict[str, object] | None = None,
    **options: object,
) -> tuple[float, float]:  # fmt: skip
    """:func:`variance_over_seeds` (the same images) and the seconds per sample of the renders.

    The scene is loaded and built once and rendered once at 1 spp before timing (caches of light sets and
    material tables, first-call costs); each seed's render is then timed alone in this process, and the
    median divided by ``spp x pixels`` is the time per sample. ``efficiency_ratio`` turns two such pairs
    into the equal-time comparison.
    """
    scene_obj = load_builtin(scene, resolution=res, **(scene_options or {}))
    scene_obj.build()
    kw = {"integrator": integrator, "sampler": sampler, **options}
    render(scene_obj, spp=1, seed=base_seed, **kw)  # warm-up
    errors, times = [], []
    for s in range(seeds):
        t0 = time.perf_counter()
        img = render(scene_obj, spp=spp, seed=base_seed + s, **kw)["color"]
        times.append(time.perf_counter() - t0)
        errors.append(mse(img, ref))
    times.sort()
    return sum(errors) / seeds, times[len(times) // 2] / (spp * res[0] * res[1])


def efficiency_ratio(variance_a: float, seconds_a: float, variance_b: float, seconds_b: float) -> float:
    """How many times more work ``a`` needs than ``b`` for the same error: ``(Var_a t_a) / (Var_b t_b)``.

    Monte Carlo efficiency is ``1 / (Var t)`` (variance times time per sample; Veach 1997, Sec. 2.5.2): with
    equal time the variance ratio of the two is this number. Above 1, ``b`` wins at equal time.
    """
    return (variance_a * seconds_a) / max(variance_b * seconds_b, 1e-300)


def mse(a: torch.Tensor, b: torch.Tensor) -> float:
    """Mean squared difference of two images."""
    return float(((a - b) ** 2).mean())


def loglog_slope(xs: list[float], ys: list[float]) -> float:
    """Least-squares slope of log(y) against log(x)."""
    lx = torch.tensor([math.log(x) for x in xs], dtype=torch.float64)
    ly = torch.tensor([math.log(max(y, 1e-300)) for y in ys], dtype=torch.float64)
    lx = lx - lx.mean()
    return float((lx * (ly - ly.mean())).sum() / (lx * lx).sum())


def ao_setup(quick: bool) -> tuple[tuple[int, int], int, int]:
    """Resolution, reference spp and number of seeds averaged."""
    return ((32, 32), 256, 2) if quick else ((96, 96), 2048, 4)


def light_setup(quick: bool) -> tuple[tuple[int, int], int, int]:
    """Reference settings of the light lessons: (resolution, reference spp, seeds averaged).

    The full study's references take 1,024 Sobol samples: their own squared error is at most
    4/1,024 (0.4%) of a 4-spp independent image's, the images the lessons compare (1.6% for
    the 16-spp end of L5's convergence), so a reference with more samples would change no row
    visibly and would cost 4x the time.
    """
    return ((24, 16), 256, 2) if quick else ((128, 96), 1024, 4)


#: Light lessons measure the lighting: emitters seen directly (whose edge pixels are noisy from
#: pixel jitter alone, the same for every light strategy) are hidden, as is common in such studies.
LIGHT_OPTIONS = {"hide_emitters": True}


def render_full(scene: str, res: tuple[int, int], spp: int, seed: int, **kw: object) -> Any:
    """The whole RenderOutput of a render of a built-in scene."""
    return render(load_builtin(scene, resolution=res), spp=spp, seed=seed, **kw)


def tonemapped_relmse(img: torch.Tensor, ref: torch.Tensor) -> float:
    """Squared error after Reinhard tone mapping ``x / (1 + x)`` (what adaptive sampling targets), relative."""
    t_img, t_ref = img / (1 + img), ref / (1 + ref)
    return float(((t_img - t_ref) ** 2 / (t_ref**2 + 1e-2)).mean())
