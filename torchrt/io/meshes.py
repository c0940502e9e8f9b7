"""Mesh files: what a reader returns (triangles, optional vertex normals and uv) and the reader for a file.

OBJ files are read by :func:`torchrt.io.obj.read_obj` (numpy, as Mitsuba 3 reads them); other
formats (PLY, STL, OFF, GLB/GLTF) by trimesh, unprocessed.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

__all__ = ["MeshArrays", "read_mesh"]


class MeshArrays(NamedTuple):
    """A triangle mesh as arrays.

    Attributes:
        vertices: (V,3) float64 positions.
        faces: (F,3) int64 vertex indices of each triangle.
        normals: (V,3) float64 vertex normals as the file gives them (not normalized), or None where the
            file gives none for some corner (the caller then makes smooth ones, as Mitsuba 3 does).
        uv: (V,2) float64 texture coordinates as stored (no flip), or None where the file has none.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None
    uv: np.ndarray | None


def read_mesh(path: str | Path) -> MeshArrays:
    """The triangles of a mesh file, by its suffix (module docstring).

    Raises:
        FileNotFoundError: no such file.
        torchrt.io.obj.ObjError: a malformed OBJ file.
        ValueError: trimesh could not read the file, or it holds no triangles.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: mesh file not found")
    if path.suffix.lower() == ".obj":
        from torchrt.io.obj import read_obj

        return read_obj(path)
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:
        raise ValueError(f"{path}: trimesh could not read it ({exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"{path} holds no triangles")
    # trimesh keeps a file's own vertex normals (PLY's nx, ny, nz) only in its cache
    normals = np.asarray(mesh.vertex_normals).copy() if "vertex_normals" in mesh._cache else None
    uv = getattr(mesh.visual, "uv", None)
    return MeshArrays(np.asarray(mesh.vertices, dtype=np.float64).copy(), np.asarray(mesh.faces, dtype=np.int64).copy(),
                      normals, None if uv is None else np.asarray(uv, dtype=np.float64).copy())  # fmt: skip
