from __future__ import annotations

import math

import pytest
import torch
import trimesh

from torchrt import Scene, SceneError


def test_empty_scene_misses_without_nan():
    scene = Scene()
    o, d = torch.zeros(5, 3), torch.tensor([[0.0, 0, 1]]).expand(5, 3).contiguous()
    hits = scene.trace(o, d)
    assert torch.equal(hits.prim_id, torch.full((5,), -1))
    assert bool(torch.isinf(hits.t).all())
    assert not bool(scene.occluded(o, d, 10.0).any())
    si = scene.interaction(o, d, hits)
    assert not si.valid.any() and not torch.isnan(si.p).any()


def test_bad_rays_miss_without_crash():
    scene = Scene()
    scene.add_sphere([0, 0, 0], 1.0)
    o = torch.tensor([[0.0, 0, -3], [0.0, 0, -3], [math.nan, 0, -3], [0.0, 0, -3]])
    d = torch.tensor([[0.0, 0, 1], [0.0, 0, 0], [0.0, 0, 1], [math.inf, 0, 1]])
    hits = scene.trace(o, d)
    assert hits.prim_id.tolist() == [0, -1, -1, -1]
    assert not torch.isnan(hits.t).any() and not torch.isnan(hits.uv).any()
    assert scene.occluded(o, d, 10.0).tolist() == [True, False, False, False]


def test_shape_and_dtype_errors():
    scene = Scene()
    scene.add_sphere([0, 0, 0], 1.0)
    with pytest.raises(ValueError, match=r"origins must have shape \['N', 3\], got \[4, 2\]"):
        scene.trace(torch.zeros(4, 2), torch.zeros(4, 3))
    with pytest.raises(ValueError, match="same N"):
        scene.trace(torch.zeros(4, 3), torch.zeros(5, 3))
    with pytest.raises(TypeError, match="float32"):
        scene.trace(torch.zeros(4, 3, dtype=torch.float64), torch.zeros(4, 3, dtype=torch.float64))
    with pytest.raises(TypeError, match=r"torch\.Tensor"):
        scene.trace([[0, 0, 0]], torch.zeros(1, 3))
    with pytest.raises(ValueError, match="t_max"):
        scene.occluded(torch.zeros(4, 3), torch.ones(4, 3), torch.ones(3))


def test_bad_geometry_errors(tmp_path):
    scene = Scene()
    v = torch.tensor([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    with pytest.raises(SceneError, match=r"floor: vertices holds 1 non-finite"):
        scene.add_mesh(torch.tensor([[0.0, 0, 0], [1, math.nan, 0], [0, 1, 0]]), [[0, 1, 2]], name="floor")
    with pytest.raises(SceneError, match=r"inf: vertices holds"):
        scene.add_mesh(torch.tensor([[0.0, 0, 0], [1, math.inf, 0], [0, 1, 0]]), [[0, 1, 2]], name="inf")
    with pytest.raises(SceneError, match=r"face indices must lie in \[0, 3\)"):
        scene.add_mesh(v, [[0, 1, 3]])
    with pytest.raises(SceneError, match="integer"):
        scene.add_mesh(v, torch.tensor([[0.0, 1.0, 2.0]]))
    with pytest.raises(SceneError, match=r"\[F, 3\]"):
        scene.add_mesh(v, [[0, 1]])
    with pytest.raises(SceneError, match=r"\[N, 3\]"):
        scene.add_mesh(torch.zeros(3, 2), [[0, 1, 2]])
    with pytest.raises(SceneError, match="radius"):
        scene.add_sphere([0, 0, 0], -1.0)
    with pytest.raises(SceneError, match="radius"):
        scene.add_sphere([0, 0, 0], math.nan)
    with pytest.raises(SceneError, match="center"):
        scene.add_sphere([0, math.nan, 0], 1.0)
    with pytest.raises(SceneError, match=r"missing\.obj: mesh file not found"):
        scene.add_trimesh(tmp_path / "missing.obj")
    bad = tmp_path / "bad.obj"
    bad.write_text("this is not an obj file\n")
    with pytest.raises(SceneError, match=r"bad\.obj"):
        scene.add_trimesh(bad)
    with pytest.raises(TypeError, match="dtype"):
        Scene(dtype=torch.int32)
    assert len(scene.shape_names) == 0  # nothing half-added


def test_degenerate_triangles_ignored():
    scene = Scene()
    v = torch.tensor([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]])
    scene.add_mesh(v, [[0, 1, 2], [0, 0, 0], [0, 1, 3]])  # collinear, a point, a real triangle
    o = torch.tensor([[0.5, 0.0, 1.0], [0.2, 0.2, 1.0]])
    hits = scene.trace(o, torch.tensor([[0.0, 0, -1]]).expand(2, 3).contiguous())
    assert hits.prim_id.tolist()[1] == 2
    assert hits.prim_id.tolist()[0] in (-1, 2)  # on the real triangle's edge, never the degenerate ones


def test_interaction_normals_ids_and_uv(bunny_mesh):
    scene = Scene()
    scene.add_trimesh(bunny_mesh, name="bunny")
    sid = scene.add_sphere([0.3, 0.1, 0.0], 0.05, name="ball")
    n = 64
    o = torch.tensor([[0.3, 0.1, -1.0]]).expand(n, 3).contiguous()
    d = (
        torch.tensor([[0.0, 0.0, 1.0]]).expand(n, 3)
        + torch.randn(n, 3, generator=torch.Generator().manual_seed(0)) * 0.01
    )
    hits = scene.trace(o, d)
    si = scene.interaction(o, d, hits)
    assert bool(si.valid.all())
    assert bool((si.shape_id == sid).all())
    torch.testing.assert_close(si.n.norm(dim=1), torch.ones(n))
    torch.testing.assert_close((si.p - torch.tensor([0.3, 0.1, 0.0])).norm(dim=1), torch.full((n,), 0.05))
    assert bool(((si.n * d).sum(1) < 0).all())  # outward sphere normal faces the camera
    assert bool(((hits.uv >= 0) & (hits.uv <= 1)).all())
    assert scene.shape_names == ["bunny", "ball"]


def test_float64_scene_and_trimesh_scene():
    scene = Scene(dtype=torch.float64)
    scene.add_trimesh(trimesh.Scene([trimesh.creation.box(extents=(1, 1, 1))]))
    hits = scene.trace(
        torch.tensor([[0.0, 0, -5]], dtype=torch.float64), torch.tensor([[0.0, 0, 1]], dtype=torch.float64)
    )
    assert float(hits.t[0]) == pytest.approx(4.5)
    assert hits.t.dtype == torch.float64


def test_intersect_rays_record():
    from torchrt import Rays

    scene = Scene()
    scene.add_sphere([0, 0, 0], 1.0)
    o = torch.tensor([[0.0, 0, -3]]).expand(3, 3).contiguous()
    d = torch.tensor([[0.0, 0, 1]]).expand(3, 3).contiguous()
    rays = Rays.make(o, d, t_max=torch.tensor([5.0, 1.5, 5.0]), t_min=torch.tensor([0.0, 0.0, 2.5]))
    hits = scene.intersect(rays)
    assert hits.prim_id.tolist() == [0, -1, 0]
    assert hits.t.tolist() == pytest.approx([2.0, math.inf, 4.0])  # t_min skips the front face
    assert len(rays.take(torch.tensor([0, 2]))) == 2
