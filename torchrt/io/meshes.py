"""Mesh files: the reader for a file, by its suffix (its result: :class:`~torchrt.io.mesh_arrays.MeshArrays`).

OBJ files are read by :func:`torchrt.io.obj.read_obj` (numpy, as Mitsuba 3 reads them); other
formats (PLY, STL, OFF, GLB/GLTF) by trimesh, unprocessed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from torchrt.io.mesh_arrays import MeshArrays
from torchrt.io.obj import read_obj

__all__ = ["MeshArrays", "read_mesh"]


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
