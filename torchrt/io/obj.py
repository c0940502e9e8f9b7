"""Wavefront OBJ meshes read with numpy, as Mitsuba 3's ``obj`` shape reads them.

What is read: ``v`` (the first three numbers; a fourth ``w`` or vertex colours after them are
ignored), ``vt`` (the first two), ``vn`` and ``f`` with corners ``v``, ``v/vt``, ``v//vn`` or
``v/vt/vn``. Every object and group of the file goes into one mesh (Mitsuba 3 does the same;
``o``, ``g``, ``s``, ``usemtl`` and ``mtllib`` are ignored). A polygon of k corners becomes the fan
of k - 2 triangles about its first corner. Corners that share the same (position, uv, normal)
indices share one vertex; vertices are numbered in the order their first corner appears.

Where torchrt differs: negative (relative) indices are accepted, as the OBJ format defines them
(Mitsuba 3 refuses them as invalid references). A file whose corners give normals for some corners
but not all returns no normals (``MeshArrays.normals`` None), so smooth normals are made for all.

The parse is a few numpy passes over the file's lines (no per-vertex Python), so a mesh of a million
triangles loads in about a second.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from torchrt.io.mesh_arrays import MeshArrays

__all__ = ["ObjError", "read_obj"]


class ObjError(ValueError):
    """An OBJ file that cannot be read (the message names the file and, where it can, the line)."""


def _floats(path: Path, lines: list[str], tag: str, width: int) -> np.ndarray:
    """(N, width) float64 of the first ``width`` numbers after each line's ``tag``."""
    if not lines:
        return np.zeros((0, width))
    skip = len(tag) + 1
    try:
        flat = np.array(" ".join(line[skip:] for line in lines).split(), dtype=np.float64)
        if flat.size == width * len(lines):
            return flat.reshape(-1, width)
        rows = [line[skip:].split()[:width] for line in lines]  # some lines carry more numbers (w, colours)
        bad = next((i for i, r in enumerate(rows) if len(r) < width), None)
        if bad is not None:
            raise ObjError(f"{path}: a '{tag}' line has fewer than {width} numbers: {lines[bad]!r}")
        return np.array(rows, dtype=np.float64)
    except ValueError as exc:
        if isinstance(exc, ObjError):
            raise
        raise ObjError(f"{path}: a '{tag}' line holds something that is not a number ({exc})") from None


def _corners(path: Path, tokens: list[str]) -> np.ndarray:
    """(C,3) int64 (position, uv, normal) indices of corner tokens as written (0 where absent)."""
    arr = np.array(tokens)
    slashes = np.char.count(arr, "/") if arr.size else np.zeros(0, dtype=np.int64)
    if arr.size and int(slashes.max()) > 2:
        raise ObjError(f"{path}: a face corner has more than three indices: {tokens[int(np.argmax(slashes > 2))]!r}")
    out = np.zeros((arr.size, 3), dtype=np.int64)
    try:
        for count in (0, 1, 2):
            sel = slashes == count
            if not sel.any():
                continue
            text = " ".join(arr[sel].tolist())
            if count == 2:
                text = text.replace("//", "/0/")
            parts = np.array(text.replace("/", " ").split(), dtype=np.int64).reshape(-1, count + 1)
            out[sel, : count + 1] = parts
    except ValueError:
        raise ObjError(f"{path}: a face corner is not of the form v, v/vt, v//vn or v/vt/vn") from None
    return out


def _resolve(path: Path, index: np.ndarray, count: int, what: str) -> np.ndarray:
    """0-based indices of 1-based (or negative, relative to the end) OBJ indices; -1 where absent (0)."""
    out = np.where(index > 0, index - 1, np.where(index < 0, count + index, -1))
    bad = (index != 0) & ((out < 0) | (out >= count))
    if bad.any():
        raise ObjError(f"{path}: a face refers to {what} {int(index[bad][0])}, but the file has {count}")
    return out


def read_obj(path: str | Path) -> MeshArrays:
    """The triangles of an OBJ file (module docstring for what is read).

    Raises:
        FileNotFoundError: no such file.
        ObjError: a malformed line, an index out of range, non-finite positions, or no faces.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: mesh file not found")
    text = path.read_bytes().decode("utf-8", errors="replace")
    groups: dict[str, list[str]] = {"v": [], "vt": [], "vn": [], "f": []}
    for raw in text.splitlines():
        line = raw.strip().replace("\t", " ", 1)
        bucket = groups.get(line.partition(" ")[0])
        if bucket is not None:
            bucket.append(line)
    positions = _floats(path, groups["v"], "v", 3)
    if not np.isfinite(positions).all():
        raise ObjError(f"{path}: non-finite vertex positions")
    texcoords = _floats(path, groups["vt"], "vt", 2)
    normals = _floats(path, groups["vn"], "vn", 3)
    faces_text = groups["f"]
    if not faces_text:
        raise ObjError(f"{path} holds no triangles (no faces)")
    per_face = [line[2:].split() for line in faces_text]
    counts = np.fromiter((len(t) for t in per_face), dtype=np.int64, count=len(per_face))
    if int(counts.min()) < 3:
        raise ObjError(f"{path}: a face has fewer than 3 corners: {faces_text[int(np.argmin(counts))]!r}")
    corners = _corners(path, [tok for t in per_face for tok in t])
    p = _resolve(path, corners[:, 0], len(positions), "vertex")
    if (corners[:, 0] == 0).any():
        raise ObjError(f"{path}: a face corner has no vertex index")
    t = _resolve(path, corners[:, 1], len(texcoords), "texture coordinate")
    n = _resolve(path, corners[:, 2], len(normals), "normal")
    # One vertex per distinct (position, uv, normal) triple, numbered by first appearance.
    if (t < 0).all() and (n < 0).all():
        vertex_of_corner, keep = p, None
    else:
        span_t, span_n = len(texcoords) + 1, len(normals) + 1
        if (len(positions) + 1) * span_t * span_n < 2**62:  # one int64 key per corner: a 1-D unique
            keys = (p * span_t + (t + 1)) * span_n + (n + 1)
        else:
            keys = np.stack([p, t, n], 1)
        _, first, inverse = np.unique(keys, axis=0 if keys.ndim == 2 else None, return_index=True,
                                      return_inverse=True)  # fmt: skip
        order = np.argsort(first, kind="stable")
        rank = np.empty_like(order)
        rank[order] = np.arange(order.size)
        vertex_of_corner, keep = rank[inverse.reshape(-1)], first[order]
    # Fan triangulation: corners (o, o + j, o + j + 1), j = 1 .. k - 2, of the face starting at corner o.
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
    tris = counts - 2
    start = np.repeat(offsets, tris)
    j = np.arange(int(tris.sum())) - np.repeat(np.cumsum(tris) - tris, tris) + 1
    faces = vertex_of_corner[np.stack([start, start + j, start + j + 1], 1)]
    if keep is None:
        return MeshArrays(positions, faces, None, None)
    vn = n[keep]
    vt = t[keep]
    vertices = positions[p[keep]]
    normal_out = normals[vn] if (vn >= 0).all() else None
    uv_out = None
    if (vt >= 0).any():
        uv_out = np.where((vt >= 0)[:, None], texcoords[np.maximum(vt, 0)] if len(texcoords) else 0.0, 0.0)
    return MeshArrays(vertices, faces, normal_out, uv_out)
