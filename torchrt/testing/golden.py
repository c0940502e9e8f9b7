"""Golden renders: small fixed-seed images whose every channel must stay the same, bit for bit.

They pin down what the renderer computes while its code moves. Each case is a scene and the
arguments of one render; :func:`render_case` renders it and ``scripts/make_golden.py`` stores the
results in ``tests/data/golden/`` (EXR, every channel in float32). Regenerate them only for a
change that is meant to alter images, and say so in the commit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["GOLDEN_CASES", "GoldenCase", "render_case"]

ROOT = Path(__file__).resolve().parents[2]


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
