from __future__ import annotations

import math

import pytest
import torch

from torchrt.camera import PerspectiveCamera, look_at

F64 = torch.float64

ORIGIN = [1.0, 2.0, -5.0]
TARGET = [0.5, -0.25, 3.0]
UP = [0.0, 1.0, 0.0]


def make_camera(width: int = 8, height: int = 6, fov: float = 50.0, **kwargs: float | str) -> PerspectiveCamera:
    return PerspectiveCamera.from_look_at(ORIGIN, TARGET, UP, fov=fov, width=width, height=height, **kwargs)


def forward_of(cam: PerspectiveCamera) -> torch.Tensor:
    return cam.world_from_camera[:3, 2]


def lane(cam: PerspectiveCamera, x: int, y: int) -> int:
    return y * cam.width + x


def angle_deg(a: torch.Tensor, b: torch.Tensor) -> float:
    a, b = a.double(), b.double()
    c = float((a @ b) / (a.norm() * b.norm()))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


# ---------------------------------------------------------------------------------------------
# look_at


def test_look_at_axis_aligned_is_identity() -> None:
    m = look_at(
        torch.zeros(3, dtype=F64), torch.tensor([0.0, 0.0, 1.0], dtype=F64), torch.tensor([0.0, 1, 0], dtype=F64)
    )
    torch.testing.assert_close(m, torch.eye(4, dtype=F64))


def test_look_at_is_rigid_and_points_at_target() -> None:
    o = torch.tensor(ORIGIN, dtype=F64)
    t = torch.tensor(TARGET, dtype=F64)
    up = torch.tensor([0.2, 3.0, 0.1], dtype=F64)  # not unit, not orthogonal to forward
    m = look_at(o, t, up)
    r = m[:3, :3]
    torch.testing.assert_close(r.T @ r, torch.eye(3, dtype=F64))
    assert float(torch.linalg.det(r)) == pytest.approx(1.0)
    torch.testing.assert_close(m[3], torch.tensor([0.0, 0, 0, 1], dtype=F64))
    torch.testing.assert_close(m[:3, 3], o)
    torch.testing.assert_close(m[:3, 2], (t - o) / (t - o).norm())
    # Camera +y lies in the plane of forward and world up, on world up's side; +x is perpendicular to both.
    assert float(m[:3, 1] @ up) > 0
    assert abs(float(m[:3, 0] @ up)) < 1e-12


def test_look_at_scale_invariant_up() -> None:
    o = torch.tensor(ORIGIN, dtype=F64)
    t = torch.tensor(TARGET, dtype=F64)
    up = torch.tensor(UP, dtype=F64)
    torch.testing.assert_close(look_at(o, t, up * 1e-10), look_at(o, t, up))
    torch.testing.assert_close(look_at(o, t, up * 1e10), look_at(o, t, up))


def test_look_at_target_equals_origin_raises() -> None:
    o = torch.tensor(ORIGIN, dtype=F64)
    with pytest.raises(ValueError, match="target"):
        look_at(o, o.clone(), torch.tensor(UP, dtype=F64))


@pytest.mark.parametrize("sign", [1.0, -1.0, 7.0])
def test_look_at_up_parallel_raises(sign: float) -> None:
    o = torch.tensor(ORIGIN, dtype=F64)
    t = torch.tensor(TARGET, dtype=F64)
    with pytest.raises(ValueError, match="up"):
        look_at(o, t, sign * (t - o))


def test_look_at_zero_up_raises() -> None:
    with pytest.raises(ValueError, match="up"):
        look_at(torch.tensor(ORIGIN, dtype=F64), torch.tensor(TARGET, dtype=F64), torch.zeros(3, dtype=F64))


# ---------------------------------------------------------------------------------------------
# primary rays


@pytest.mark.parametrize("fov_axis", ["x", "y"])
def test_image_centre_maps_to_forward(fov_axis: str) -> None:
    cam = make_camera(width=8, height=6, fov_axis=fov_axis)
    # raster (w/2, h/2) = (4, 3): pixel (4, 3) with offset (0, 0)
    o, d = cam.generate_rays(torch.tensor([lane(cam, 4, 3)]), torch.zeros(1, 2))
    fwd = torch.tensor(TARGET, dtype=F64) - torch.tensor(ORIGIN, dtype=F64)
    fwd = fwd / fwd.norm()
    torch.testing.assert_close(d[0].double(), fwd, atol=1e-6, rtol=0)
    torch.testing.assert_close(o[0].double(), torch.tensor(ORIGIN, dtype=F64), atol=1e-6, rtol=0)


def test_odd_resolution_centre_maps_to_forward() -> None:
    cam = make_camera(width=7, height=5)
    _, d = cam.generate_rays(torch.tensor([lane(cam, 3, 2)]), torch.full((1, 2), 0.5))
    torch.testing.assert_close(d[0].double(), forward_of(cam), atol=1e-6, rtol=0)


def test_axis_orientation() -> None:
    # Identity camera (Mitsuba convention): raster +x is world -x, raster +y (down) is world -y.
    cam = PerspectiveCamera(torch.eye(4), fov=60, width=4, height=4)
    idx = torch.tensor([lane(cam, 3, 0), lane(cam, 0, 3)])
    _, d = cam.generate_rays(idx, torch.full((2, 2), 0.5))
    assert d[0, 0] < 0 and d[0, 1] > 0 and d[0, 2] > 0  # top right
    assert d[1, 0] > 0 and d[1, 1] < 0 and d[1, 2] > 0  # bottom left


def test_directions_are_unit_and_float32() -> None:
    cam = make_camera(width=13, height=9, fov=90)
    g = torch.Generator().manual_seed(1)
    idx = torch.arange(cam.num_pixels)
    o, d = cam.generate_rays(idx, torch.rand(cam.num_pixels, 2, generator=g))
    assert o.dtype == torch.float32 and d.dtype == torch.float32
    assert o.shape == d.shape == (cam.num_pixels, 3)
    torch.testing.assert_close(d.norm(dim=1), torch.ones(cam.num_pixels), atol=1e-6, rtol=0)


@pytest.mark.parametrize("fov_axis", ["x", "y"])
@pytest.mark.parametrize(("width", "height"), [(7, 4), (3, 11)])
def test_project_inverts_generate_rays(fov_axis: str, width: int, height: int) -> None:
    cam = make_camera(width=width, height=height, fov=65.0, fov_axis=fov_axis)
    g = torch.Generator().manual_seed(2)
    idx = torch.arange(cam.num_pixels)
    u = torch.rand(cam.num_pixels, 2, generator=g)
    o, d = cam.generate_rays(idx, u)
    expected_xy = torch.stack(
        [(idx % width).double() + u[:, 0].double(), (idx // width).double() + u[:, 1].double()], -1
    )
    fwd = forward_of(cam)
    for t in (0.5, 3.0, 20.0):
        p = o.double() + t * d.double()
        xy, z = cam.project(p)
        torch.testing.assert_close(xy, expected_xy, atol=1e-4, rtol=0)
        torch.testing.assert_close(z, t * (d.double() @ fwd), atol=1e-5, rtol=0)
        assert bool((z > 0).all())


def test_project_float32_points() -> None:
    cam = make_camera(width=7, height=4)
    idx = torch.arange(cam.num_pixels)
    u = torch.full((cam.num_pixels, 2), 0.25)
    o, d = cam.generate_rays(idx, u)
    xy, z = cam.project(o + 2.0 * d)
    assert xy.dtype == torch.float32 and z.dtype == torch.float32
    expected = torch.stack([(idx % 7).float() + 0.25, (idx // 7).float() + 0.25], -1)
    torch.testing.assert_close(xy, expected, atol=1e-3, rtol=0)


def test_project_behind_camera_has_negative_depth() -> None:
    cam = make_camera()
    _, z = cam.project((torch.tensor(ORIGIN, dtype=F64) - 3 * forward_of(cam))[None])
    assert float(z[0]) == pytest.approx(-3.0)


def test_raster_and_camera_matrices_are_consistent() -> None:
    cam = make_camera(width=10, height=3, fov=70)
    ras = torch.tensor([[0.0, 0.0], [10.0, 3.0], [2.5, 1.25]], dtype=F64)
    h = torch.cat([ras, torch.ones(3, 2, dtype=F64)], -1)
    pc = h @ cam.camera_from_raster().T
    torch.testing.assert_close(pc[:, 2], torch.ones(3, dtype=F64))
    back = pc @ cam.raster_from_camera().T
    torch.testing.assert_close(back[:, :2] / back[:, 3:], ras)


@pytest.mark.parametrize(("width", "height"), [(8, 6), (6, 8)])
def test_fov_along_x(width: int, height: int) -> None:
    fov = 40.0
    cam = make_camera(width=width, height=height, fov=fov, fov_axis="x")
    # raster (0, h/2): pixel (0, h/2) with offset (0, 0); raster (w, h/2) the other edge.
    idx = torch.tensor([lane(cam, 0, height // 2), lane(cam, width - 1, height // 2)])
    _, d = cam.generate_rays(idx, torch.tensor([[0.0, 0.0], [1.0, 0.0]]))
    assert angle_deg(d[0], forward_of(cam)) == pytest.approx(fov / 2, abs=1e-4)
    assert angle_deg(d[1], forward_of(cam)) == pytest.approx(fov / 2, abs=1e-4)
    assert angle_deg(d[0], d[1]) == pytest.approx(fov, abs=1e-4)
    # Vertical half angle follows from the aspect ratio.
    _, dv = cam.generate_rays(torch.tensor([lane(cam, width // 2, 0)]), torch.zeros(1, 2))
    expected = math.degrees(math.atan(math.tan(math.radians(fov / 2)) * height / width))
    assert angle_deg(dv[0], forward_of(cam)) == pytest.approx(expected, abs=1e-4)


def test_fov_along_y() -> None:
    fov = 40.0
    cam = make_camera(width=8, height=6, fov=fov, fov_axis="y")
    _, d = cam.generate_rays(torch.tensor([lane(cam, 4, 0)]), torch.zeros(1, 2))
    assert angle_deg(d[0], forward_of(cam)) == pytest.approx(fov / 2, abs=1e-4)
    _, dx = cam.generate_rays(torch.tensor([lane(cam, 0, 3)]), torch.zeros(1, 2))
    expected = math.degrees(math.atan(math.tan(math.radians(fov / 2)) * 8 / 6))
    assert angle_deg(dx[0], forward_of(cam)) == pytest.approx(expected, abs=1e-4)


# ---------------------------------------------------------------------------------------------
# thin lens


def test_thin_lens_rays_meet_on_focus_plane() -> None:
    f, radius = 4.0, 0.3
    cam = make_camera(width=7, height=5, lens_radius=radius, focus_distance=f)
    pin = make_camera(width=7, height=5)
    g = torch.Generator().manual_seed(3)
    n_lens = 64
    fwd = forward_of(cam)
    origin = torch.tensor(ORIGIN, dtype=F64)
    for x, y in [(0, 0), (3, 2), (6, 4), (5, 1)]:
        idx = torch.full((n_lens,), lane(cam, x, y))
        u_film = torch.tensor([[0.3, 0.7]]).expand(n_lens, 2)
        u_lens = torch.rand(n_lens, 2, generator=g)
        o, d = cam.generate_rays(idx, u_film, u_lens)
        o, d = o.double(), d.double()
        # origins on the lens disk, spread out (the test would be vacuous otherwise)
        offs = o - origin
        assert float(offs.norm(dim=1).max()) <= radius + 1e-6
        assert float(offs.norm(dim=1).max()) > radius / 2
        torch.testing.assert_close(offs @ fwd, torch.zeros(n_lens, dtype=F64), atol=1e-6, rtol=0)
        # every ray reaches view depth f at the same point
        t = f / (d @ fwd)
        p = o + t[:, None] * d
        torch.testing.assert_close(p, p[:1].expand_as(p), atol=1e-5, rtol=0)
        # which is where the pinhole ray of the same film sample crosses that depth
        po, pd = pin.generate_rays(idx[:1], u_film[:1])
        q = po.double() + (f / (pd.double() @ fwd))[:, None] * pd.double()
        torch.testing.assert_close(p[0], q[0], atol=1e-5, rtol=0)
        xy, z = cam.project(p)
        torch.testing.assert_close(z, torch.full((n_lens,), f, dtype=F64), atol=1e-5, rtol=0)
        torch.testing.assert_close(xy[0], torch.tensor([x + 0.3, y + 0.7], dtype=F64), atol=1e-4, rtol=0)


def test_thin_lens_without_u_lens_raises() -> None:
    cam = make_camera(lens_radius=0.1, focus_distance=2.0)
    with pytest.raises(ValueError, match="u_lens"):
        cam.generate_rays(torch.tensor([0]), torch.zeros(1, 2))


def test_pinhole_ignores_u_lens() -> None:
    cam = make_camera()
    idx = torch.arange(5)
    u = torch.full((5, 2), 0.5)
    a = cam.generate_rays(idx, u)
    b = cam.generate_rays(idx, u, torch.rand(5, 2, generator=torch.Generator().manual_seed(0)))
    torch.testing.assert_close(a, b)


# ---------------------------------------------------------------------------------------------
# validation and bookkeeping


@pytest.mark.parametrize("fov", [0.0, 180.0, -10.0, 200.0, float("nan")])
def test_bad_fov_raises(fov: float) -> None:
    with pytest.raises(ValueError, match="fov"):
        PerspectiveCamera(torch.eye(4), fov=fov, width=4, height=4)


@pytest.mark.parametrize(("width", "height"), [(0, 4), (4, 0), (-3, 4), (0, 0)])
def test_bad_resolution_raises(width: int, height: int) -> None:
    with pytest.raises(ValueError, match="resolution"):
        PerspectiveCamera(torch.eye(4), fov=45, width=width, height=height)


@pytest.mark.parametrize("axis", ["z", "X", "", "diagonal"])
def test_bad_fov_axis_raises(axis: str) -> None:
    with pytest.raises(ValueError, match="fov_axis"):
        PerspectiveCamera(torch.eye(4), fov=45, width=4, height=4, fov_axis=axis)


@pytest.mark.parametrize(("lens_radius", "focus_distance"), [(-0.1, 1.0), (0.1, 0.0), (0.1, -2.0)])
def test_bad_lens_raises(lens_radius: float, focus_distance: float) -> None:
    with pytest.raises(ValueError, match=r"lens_radius|focus_distance"):
        PerspectiveCamera(
            torch.eye(4), fov=45, width=4, height=4, lens_radius=lens_radius, focus_distance=focus_distance
        )


def test_valid_extremes_construct() -> None:
    PerspectiveCamera(torch.eye(4), fov=1e-3, width=1, height=1)
    PerspectiveCamera(torch.eye(4), fov=179.9, width=1, height=1000, fov_axis="y")


def test_num_pixels() -> None:
    assert make_camera(width=7, height=5).num_pixels == 35


def test_previous_transform() -> None:
    cam = make_camera()
    assert cam.prev_world_from_camera is not None
    torch.testing.assert_close(cam.prev_world_from_camera, cam.world_from_camera)
    p = torch.tensor([[0.3, 0.2, 1.0]], dtype=F64)
    torch.testing.assert_close(cam.project(p, previous=True), cam.project(p))

    # Previous camera shifted by +1 along world x (its left): the point moves from the left edge to the centre.
    prev = torch.eye(4).tolist()
    prev[0][3] = 1.0
    moved = PerspectiveCamera(torch.eye(4), fov=90, width=10, height=10, prev_world_from_camera=prev)
    assert moved.prev_world_from_camera.dtype == F64
    xy_now, _ = moved.project(torch.tensor([[1.0, 0.0, 1.0]], dtype=F64))
    xy_prev, z_prev = moved.project(torch.tensor([[1.0, 0.0, 1.0]], dtype=F64), previous=True)
    torch.testing.assert_close(xy_now, torch.tensor([[0.0, 5.0]], dtype=F64))
    torch.testing.assert_close(xy_prev, torch.tensor([[5.0, 5.0]], dtype=F64))
    torch.testing.assert_close(z_prev, torch.tensor([1.0], dtype=F64))
