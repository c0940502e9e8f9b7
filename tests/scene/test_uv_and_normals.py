"""Surface coordinates as Mitsuba 3 defines them (mesh files, cube, disk, rotated spheres) and the
smooth normals it makes for a mesh file without any."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

import torchrt
from torchrt.geometry.normals import angle_weighted_normals
from torchrt.io.obj import read_obj
from torchrt.scene.scene import SceneError

ROOT = Path(__file__).resolve().parents[2]
WEDGE = ROOT / "scenes" / "meshes" / "uv_wedge.obj"


def _uv(scene, origins, directions):
    o, d = torch.tensor(origins, dtype=torch.float32), torch.tensor(directions, dtype=torch.float32)
    si = scene.interaction(o, d, scene.trace(o, d), with_uv=True)
    assert bool(si.valid.all())
    return si.uv


@pytest.mark.parametrize(("flip", "expected_v"), [(None, 0.75), (True, 0.75), (False, 0.25)])
def test_obj_texture_coordinates_are_flipped_by_default(flip, expected_v):
    shape = {"type": "obj", "filename": str(WEDGE), **({} if flip is None else {"flip_tex_coords": flip})}
    scene = torchrt.load_scene({"shapes": [shape]})
    # the strip's left panel runs from x=-1 (u 0) to the crease at x=0 (u 0.5); y is the file's v
    uv = _uv(scene, [[-0.5, 0.25, 5.0]], [[0.0, 0.0, -1.0]])
    torch.testing.assert_close(uv[0], torch.tensor([0.25, expected_v]), atol=1e-5, rtol=0)


def test_ply_texture_coordinates_are_not_flipped(tmp_path):
    ply = tmp_path / "tri.ply"
    ply.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                   "property float s\nproperty float t\nelement face 1\nproperty list uchar int vertex_indices\n"
                   "end_header\n0 0 0 0 0.2\n1 0 0 1 0.2\n0 1 0 0 0.8\n3 0 1 2\n")  # fmt: skip
    scene = torchrt.load_scene({"shapes": [{"type": "ply", "filename": str(ply)}]})
    uv = _uv(scene, [[0.25, 0.5, 1.0]], [[0.0, 0.0, -1.0]])
    torch.testing.assert_close(uv[0], torch.tensor([0.25, 0.2 + 0.5 * 0.6]), atol=1e-5, rtol=0)


def test_bad_flip_tex_coords_names_the_key():
    with pytest.raises(SceneError, match=r"shapes\[0\].flip_tex_coords: expected true or false"):
        torchrt.load_scene({"shapes": [{"type": "obj", "filename": str(WEDGE), "flip_tex_coords": "yes"}]})


def test_cube_faces_are_mapped_as_mitsuba_maps_them():
    """Mitsuba 3's cube: on the +z face u = (y + 1) / 2 and v = (x + 1) / 2; on -z, u = (x + 1) / 2."""
    scene = torchrt.load_scene({"shapes": [{"type": "cube"}]})
    uv = _uv(scene, [[0.8, -0.6, 5.0], [0.8, -0.6, -5.0], [5.0, 0.2, 0.4]],
             [[0.0, 0.0, -1.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])  # fmt: skip
    torch.testing.assert_close(uv[0], torch.tensor([0.2, 0.9]), atol=1e-5, rtol=0)
    # -z face: corners 3, 1, 0, 2 = (x,y) (1,1), (1,-1), (-1,-1), (-1,1): u = (1 - y) / 2, v = (x + 1) / 2
    torch.testing.assert_close(uv[1], torch.tensor([0.8, 0.9]), atol=1e-5, rtol=0)
    # +x face: corners 1, 3, 7, 5 = (y,z) (-1,-1), (1,-1), (1,1), (-1,1): u = (y + 1) / 2, v = (1 - z) / 2
    torch.testing.assert_close(uv[2], torch.tensor([0.6, 0.3]), atol=1e-5, rtol=0)


def test_disk_uv_is_polar():
    scene = torchrt.load_scene({"shapes": [{"type": "disk", "to_world": [{"scale": 2.0}]}]})
    uv = _uv(scene, [[1.0, 1.0, 3.0], [0.0, -1.0, 3.0], [1.2, -0.01, 3.0]], [[0.0, 0.0, -1.0]] * 3)
    torch.testing.assert_close(uv[0], torch.tensor([math.sqrt(0.5), 0.125]), atol=1e-5, rtol=0)
    torch.testing.assert_close(uv[1], torch.tensor([0.5, 0.75]), atol=1e-5, rtol=0)
    assert 0.99 < float(uv[2, 1]) < 1.0  # just below the seam: phi close to 2 pi, not interpolated across it


def test_sphere_uv_is_measured_in_its_own_frame():
    """Rotated 90 degrees about x, the sphere's local +z pole (v = 0) sits at world -y."""
    rotated = {"type": "sphere", "to_world": [{"rotate": {"axis": [1, 0, 0], "angle": 90}}]}
    scene = torchrt.load_scene({"shapes": [rotated]})
    uv = _uv(scene, [[0.0, -5.0, 0.0], [0.0, 5.0, 0.0]], [[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    torch.testing.assert_close(uv[:, 1], torch.tensor([0.0, 1.0]), atol=1e-3, rtol=0)
    plain = torchrt.load_scene({"shapes": [{"type": "sphere"}]})
    assert abs(float(_uv(plain, [[0.0, -5.0, 0.0]], [[0.0, 1.0, 0.0]])[0, 1]) - 0.5) < 1e-4  # equator


def _brute_normals(v: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
    out = torch.zeros_like(v)
    for tri in f.tolist():
        p = v[tri]
        n = torch.linalg.cross(p[1] - p[0], p[2] - p[0])
        if float(n.norm()) == 0:
            continue
        n = n / n.norm()
        for k in range(3):
            a, b = p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]
            angle = math.acos(max(-1.0, min(1.0, float(a @ b / (a.norm() * b.norm())))))
            for j in range(len(v)):  # every vertex at this corner's position
                if torch.equal(v[j], v[tri[k]]):
                    out[j] += angle * n
    return torch.nn.functional.normalize(out, dim=1)


def test_angle_weighted_normals_match_brute_force_and_ignore_uv_seams():
    g = torch.Generator().manual_seed(3)
    v = torch.randn(12, 3, generator=g, dtype=torch.float64)
    v = torch.cat([v, v[:3]])  # vertices 12..14 repeat 0..2, as a texture seam splits them
    f = torch.randint(0, 15, (20, 3), generator=g)
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    got = angle_weighted_normals(v, f)
    used = torch.zeros(len(v), dtype=torch.bool)
    used[f.flatten()] = True
    used[:3] |= used[12:15]
    used[12:15] = used[:3]
    torch.testing.assert_close(got[used], _brute_normals(v, f)[used], rtol=1e-9, atol=1e-9)
    torch.testing.assert_close(got[:3], got[12:15])


def test_mesh_files_without_normals_are_smooth_unless_face_normals():
    """The wedge's crease: the two panels' normals average to +z there (Mitsuba 3 does the same)."""
    smooth = torchrt.load_scene({"shapes": [{"type": "obj", "filename": str(WEDGE)}]})
    faceted = torchrt.load_scene({"shapes": [{"type": "obj", "filename": str(WEDGE), "face_normals": True}]})
    o, d = torch.tensor([[-0.01, 0.5, 5.0]]), torch.tensor([[0.0, 0.0, -1.0]])
    ns_smooth = smooth.interaction(o, d, smooth.trace(o, d)).ns[0]
    ns_faceted = faceted.interaction(o, d, faceted.trace(o, d)).ns[0]
    assert float(ns_smooth[2]) > 0.999 > float(ns_faceted[2])


def test_an_obj_files_own_normals_are_used():
    """The bunny's ``vn`` lines are its shading normals; a file without them gets none."""
    bunny = ROOT / "scenes" / "meshes" / "bunny.obj"
    mesh = read_obj(bunny)
    lines = bunny.read_text().splitlines()
    first_v = next(line for line in lines if line.startswith("v "))
    first_vn = next(line for line in lines if line.startswith("vn "))
    assert mesh.normals is not None and mesh.normals.shape == mesh.vertices.shape
    row = int(np.argmin(np.abs(mesh.vertices - [float(x) for x in first_v.split()[1:]]).sum(1)))
    np.testing.assert_allclose(mesh.normals[row], [float(x) for x in first_vn.split()[1:]])
    assert read_obj(WEDGE).normals is None  # it has none
