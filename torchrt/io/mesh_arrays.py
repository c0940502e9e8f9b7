"""What a mesh file reader returns: triangles with optional per-vertex normals and texture coordinates."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["MeshArrays"]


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
