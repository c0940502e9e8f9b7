"""Built-in scenes: the files in ``scenes/`` by name, and generated ones (``many_lights``).

The files are found through :func:`torchrt.scene.data.scenes_dir`: the copy inside an installed
wheel, else the source tree's ``scenes/``.

``torchrt render cornell_box`` and ``load_builtin("many_lights", count=1000)`` both go through
here; every scene is documented in scenes/README.md.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from torchrt.sampling.hashing import hash_uniform
from torchrt.scene.data import scenes_dir
from torchrt.scene.loader import load_scene
from torchrt.scene.scene import Scene, SceneError

__all__ = ["SCENES_DIR", "builtin_names", "load_builtin", "many_lights", "synthetic_sky"]

SCENES_DIR = scenes_dir()
GENERATED = ("many_lights",)


def builtin_names() -> list[str]:
    """Names of the built-in scenes: the scene files in ``scenes/`` and the generated ones."""
    files = sorted(p.stem for p in SCENES_DIR.glob("*.json")) if SCENES_DIR.is_dir() else []
    return [*files, *GENERATED]


def many_lights(count: int = 1000, seed: int = 0) -> dict[str, Any]:
    """A floor under ``count`` small spherical lights of random colours on a grid (10 to 100,000).

    Positions and colours are counter-based hashes of the light index, so the scene is the same
    for a given (count, seed) on every machine.

    Raises:
        SceneError: ``count`` outside 1..100,000.
    """
    if not 1 <= count <= 100_000:
        raise SceneError(f"many_lights: count must be in 1..100000, got {count}")
    idx = torch.arange(count)
    side = math.ceil(math.sqrt(count))
    u = [hash_uniform(idx, 0, d, seed).tolist() for d in range(5)]
    shapes: list[dict[str, Any]] = [
        {"name": "floor", "type": "rectangle", "material": {"type": "diffuse", "reflectance": 0.6},
         "to_world": [{"scale": 4.0}, {"rotate": {"axis": [1, 0, 0], "angle": -90}}]},
    ]  # fmt: skip
    radius = 1.5 / side
    for i in range(count):
        gx, gz = i % side, i // side
        x = -3.5 + 7.0 * (gx + 0.25 + 0.5 * u[0][i]) / side
        z = -3.5 + 7.0 * (gz + 0.25 + 0.5 * u[1][i]) / side
        color = [2.0 + 30.0 * c for c in (u[2][i], u[3][i], u[4][i])]
        shapes.append(
            {"name": f"light {i}", "type": "sphere", "center": [x, 0.3 + 0.5 * u[0][i], z], "radius": radius,
             "emitter": {"type": "area", "radiance": color}}
        )  # fmt: skip
    return {
        "camera": {"type": "perspective", "fov": 55, "resolution": [256, 192],
                   "to_world": [{"lookat": {"origin": [0, 4.5, 6.5], "target": [0, 0, 0], "up": [0, 1, 0]}}]},
        "render": {"integrator": "direct", "spp": 4},
        "shapes": shapes,
    }  # fmt: skip


def synthetic_sky(
    width: int = 256, height: int = 128, sun_direction: tuple[float, float, float] = (0.4, 0.5, 0.3)
) -> torch.Tensor:
    """An HDR sky in latitude-longitude layout: a blue gradient, a bright ground bounce and a small sun.

    Rows go from +y (top) to -y; ``phi`` runs over the columns. The sun is a disk of about 1.5
    degrees with radiance 50,000, the sky 0.3 to 1.5: the dynamic range that makes environment
    importance sampling matter (L9).

    Returns:
        (1,3,H,W) float32 radiance.
    """
    theta = (torch.arange(height, dtype=torch.float64) + 0.5) / height * math.pi
    phi = (torch.arange(width, dtype=torch.float64) + 0.5) / width * 2 * math.pi
    th, ph = torch.meshgrid(theta, phi, indexing="ij")
    d = torch.stack([torch.sin(th) * torch.cos(ph), torch.cos(th), torch.sin(th) * torch.sin(ph)], 0)
    up = d[1].clamp(min=0)
    sky = torch.stack([0.3 + 0.4 * (1 - up), 0.5 + 0.5 * (1 - up), 0.9 + 0.6 * up], 0)
    ground = torch.tensor([0.25, 0.22, 0.2], dtype=torch.float64)[:, None, None].expand_as(sky)
    img = torch.where(d[1:2] >= 0, sky, ground)
    sun = torch.nn.functional.normalize(torch.tensor(sun_direction, dtype=torch.float64), dim=0)
    cos_sun = (d * sun[:, None, None]).sum(0)
    img = (
        img
        + torch.where(cos_sun > math.cos(math.radians(1.5)), 50000.0, 0.0)
        * torch.tensor([1.0, 0.95, 0.85], dtype=torch.float64)[:, None, None]
    )
    return img.float()[None]


def load_builtin(name: str, frame: int = 0, **overrides: Any) -> Scene:
    """Load a built-in scene by name.

    ``many_lights`` takes ``count`` and ``seed_lights``; other overrides go to :func:`load_scene`.

    Raises:
        SceneError: an unknown name (the message lists the built-in names).
    """
    if name == "many_lights":
        count, seed = int(overrides.pop("count", 1000)), int(overrides.pop("seed_lights", 0))
        scene = load_scene(many_lights(count, seed), **overrides)
        scene.source = f"many_lights:{count}"
        return scene
    path = SCENES_DIR / f"{name}.json"
    if not path.is_file():
        raise SceneError(f"{name}: not a built-in scene; built-in: {', '.join(builtin_names())}")
    return load_scene(path, frame=frame, **overrides)
