"""torchrt.io.obj.read_obj: Mitsuba 3's reading of OBJ files, its errors, and agreement with trimesh."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from torchrt.io.obj import ObjError, read_obj

ROOT = Path(__file__).resolve().parents[2]


def _write(tmp_path: Path, text: str, name: str = "m.obj") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _triangles(mesh) -> np.ndarray:
    """The triangles as sorted rows of their corner positions (independent of vertex numbering)."""
    rows = mesh.vertices[mesh.faces].reshape(len(mesh.faces), 9)
    return rows[np.lexsort(rows.T[::-1])]


QUAD = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"


def test_positions_only_keep_the_files_vertex_numbering(tmp_path):
    mesh = read_obj(_write(tmp_path, QUAD + "f 1 2 3\nf 1 3 4\n"))
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [0, 2, 3]])
    assert mesh.vertices.shape == (4, 3) and mesh.normals is None and mesh.uv is None


def test_polygons_become_fans_about_their_first_corner(tmp_path):
    text = QUAD + "v 0.5 2 0\nf 1 2 3 5 4\n"
    mesh = read_obj(_write(tmp_path, text))
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [0, 2, 4], [0, 4, 3]])


def test_corners_with_uv_and_normals_are_split_where_they_differ(tmp_path):
    text = QUAD + "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nvn 0 0 -1\n" + "f 1/1/1 2/2/1 3/3/1\nf 1/1/2 3/3/2 4/4/2\n"
    mesh = read_obj(_write(tmp_path, text))
    # corners 1 and 3 appear with two normals each: 4 + 2 vertices, numbered by first appearance
    assert mesh.vertices.shape == (6, 3)
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [3, 4, 5]])
    np.testing.assert_array_equal(mesh.normals[:, 2], [1, 1, 1, -1, -1, -1])
    np.testing.assert_array_equal(mesh.uv, [[0, 0], [1, 0], [1, 1], [0, 0], [1, 1], [0, 1]])


def test_every_corner_form_and_negative_indices(tmp_path):
    text = QUAD + "vt 0.25 0.75\nvn 0 1 0\n" + "f 1//1 2//1 3//1\nf -4/-1 -2/1 -1/1\n"
    mesh = read_obj(_write(tmp_path, text))
    assert mesh.normals is None  # the second face's corners give no normal
    np.testing.assert_allclose(mesh.uv[-1], [0.25, 0.75])  # no flip: the caller flips (Mitsuba's default for OBJ)
    np.testing.assert_allclose(mesh.vertices[mesh.faces[1]], [[0, 0, 0], [1, 1, 0], [0, 1, 0]])


def test_extra_numbers_objects_groups_and_comments_are_ignored(tmp_path):
    text = ("# a comment\nmtllib x.mtl\no one\nv 0 0 0 1.0\nv 1 0 0 0.5 0.5 0.5\nv 1 1 0\n"
            "g two\nusemtl red\ns 1\n\tf 1 2 3  \nvt 0.5 0.5 0\n")  # fmt: skip
    mesh = read_obj(_write(tmp_path, text))
    np.testing.assert_array_equal(mesh.vertices, [[0, 0, 0], [1, 0, 0], [1, 1, 0]])
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2]])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (QUAD + "f 1 2 9\n", r"refers to vertex 9, but the file has 4"),
        (QUAD + "f 1/5 2/5 3/5\n", r"refers to texture coordinate 5, but the file has 0"),
        (QUAD + "f 1//2 2//2 3//2\nvn 0 0 1\n", r"refers to normal 2, but the file has 1"),
        (QUAD + "f 1 2\n", r"fewer than 3 corners"),
        (QUAD + "f 1/1/1/1 2 3\n", r"more than three indices"),
        (QUAD + "f 1 two 3\n", r"not of the form v, v/vt"),
        ("v 0 0\nf 1 1 1\n", r"fewer than 3 numbers"),
        ("v 0 0 x\nf 1 1 1\n", r"not a number"),
        ("v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", r"non-finite vertex positions"),
        (QUAD, r"holds no triangles"),
    ],
)
def test_malformed_files_name_the_file_and_the_fault(tmp_path, text, message):
    path = _write(tmp_path, text, "bad.obj")
    with pytest.raises(ObjError, match=message) as err:
        read_obj(path)
    assert "bad.obj" in str(err.value)


def test_a_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"missing\.obj"):
        read_obj(tmp_path / "missing.obj")


def test_same_triangles_as_trimesh_on_the_bunny_and_the_wedge():
    trimesh = pytest.importorskip("trimesh")
    for name in ("bunny.obj", "uv_wedge.obj"):
        path = ROOT / "scenes" / "meshes" / name
        ours = read_obj(path)
        theirs = trimesh.load(path, force="mesh", process=False)
        np.testing.assert_array_equal(_triangles(ours), _triangles(theirs), err_msg=name)
