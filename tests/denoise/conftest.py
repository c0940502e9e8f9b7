"""A synthetic G-buffer sequence: flat-coloured regions with depth, normal, mesh-id guides, noise and motion."""

from __future__ import annotations

import pytest
import torch

INF = float("inf")


def scene_frame(
    t: int,
    size: int = 64,
    velocity: float = 0.0,
    seed: int = 0,
    noise: bool = True,
    dtype: torch.dtype = torch.float32,
) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
    """Frame ``t`` of a scene panning right by ``velocity`` pixels per frame, and its noise-free colour.

    Regions: a back wall (mesh 0, depth 10, checker albedo), a box in front (mesh 1, depth 4, brighter light), a
    floor slanted towards the camera (mesh 2, depth ramp), a light (mesh 3, emission 5, albedo 0) and background
    sky (mesh -1, depth inf, radiance 0.3) in a corner. The noise is multiplicative, exponential with mean 1
    (standard deviation 1, like a 1-spp estimate), on the reflected light only.
    """
    h = w = size
    y = torch.arange(h, dtype=torch.float64)[:, None].expand(h, w) + 0.5
    x = torch.arange(w, dtype=torch.float64)[None, :].expand(h, w) + 0.5
    u = x - velocity * t  # world coordinate that the pixel sees
    mesh = torch.zeros(h, w, dtype=torch.float64)
    depth = torch.full((h, w), 10.0, dtype=torch.float64)
    normal = torch.zeros(3, h, w, dtype=torch.float64)
    normal[2] = 1.0
    checker = ((torch.floor(u / 8) + torch.floor(y / 8)) % 2 == 0).double()
    albedo = torch.stack([0.3 + 0.5 * checker, 0.3 + 0.2 * checker, 0.2 + 0.1 * checker])
    illum = 0.5 + 0.3 * torch.sin(u / 9.0) * torch.cos(y / 11.0)
    emission = torch.zeros(3, h, w, dtype=torch.float64)

    box = (u >= 16) & (u < 40) & (y >= 12) & (y < 40)
    mesh[box], depth[box] = 1.0, 4.0
    albedo[:, box] = torch.tensor([0.2, 0.6, 0.9], dtype=torch.float64)[:, None]
    illum = torch.where(box, 1.5 * illum, illum)

    floor = y >= 48
    mesh[floor] = 2.0
    depth = torch.where(floor, 6.0 - 0.05 * (y - 48), depth)
    normal[:, floor] = torch.tensor([0.0, 0.6, 0.8], dtype=torch.float64)[:, None]
    albedo[:, floor] = 0.5

    light = (u >= 48) & (u < 54) & (y >= 4) & (y < 10)
    mesh[light], depth[light] = 3.0, 9.0
    albedo[:, light] = 0.0
    emission[:, light] = 5.0

    sky = (torch.remainder(u, 64.0) < 8) & (y < 8) & ~light
    mesh[sky], depth[sky] = -1.0, INF
    albedo[:, sky], normal[:, sky] = 0.0, 0.0
    sky_radiance = 0.3

    reflected = albedo * illum
    ref = torch.where(sky, sky_radiance, reflected + emission)
    if noise:
        g = torch.Generator().manual_seed(seed * 1000 + t)
        factor = -torch.log(torch.rand(3, h, w, generator=g, dtype=torch.float64).clamp_min(1e-12))
        color = torch.where(sky, sky_radiance, reflected * factor + emission)
    else:
        color = ref.clone()
    frame = {
        "color": color,
        "albedo": albedo,
        "normal": normal,
        "depth": depth[None],
        "mesh_id": mesh[None],
        "emission": emission,
        "motion": torch.stack([torch.full((h, w), -velocity, dtype=torch.float64), torch.zeros(h, w)]),
    }
    out = {k: v[None].to(dtype) for k, v in frame.items()}
    return out, ref[None].to(dtype)


@pytest.fixture(autouse=True)
def _one_thread():
    """Run each test here on one intra-op thread, then restore the setting.

    The images are at most 64x64, so a second thread buys nothing, while OpenMP threads on oversubscribed cores
    are pathological: this folder took 86 s with 2 threads under a load of 6 on 2 cores, and 2.9 s with 1.
    """
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture
def scene():
    """The :func:`scene_frame` factory."""
    return scene_frame


@pytest.fixture
def sequence():
    """``sequence(n, **kw) -> (frames, references)`` of :func:`scene_frame`."""

    def make(n: int, **kw):
        pairs = [scene_frame(t, **kw) for t in range(n)]
        return [p[0] for p in pairs], [p[1] for p in pairs]

    return make


def flat_frame(h: int = 16, w: int = 16, value: float = 0.5, dtype: torch.dtype = torch.float32):
    """A frame of constant colour with constant guides (every filter must leave its colour unchanged)."""
    n = torch.zeros(1, 3, h, w, dtype=dtype)
    n[:, 2] = 1.0
    return {
        "color": torch.full((1, 3, h, w), value, dtype=dtype),
        "albedo": torch.full((1, 3, h, w), 0.5, dtype=dtype),
        "normal": n,
        "depth": torch.full((1, 1, h, w), 3.0, dtype=dtype),
        "mesh_id": torch.zeros(1, 1, h, w, dtype=dtype),
    }


@pytest.fixture
def flat():
    return flat_frame
