"""4x4 transforms from scene descriptions: matrices or ordered lists of operations.

A list ``[A, B]`` means "A, then B", i.e. the matrix ``B @ A`` (Mitsuba's order inside
``<transform>``). Rotations are by ``angle`` degrees about ``axis`` (right-handed, Rodrigues).
:func:`lookat_up` completes a ``lookat`` without ``up`` the way Mitsuba 3's XML reader does, and
:func:`transform_point` applies a matrix to a point.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import torch

from torchrt.camera.perspective import look_at

__all__ = [
    "TransformError",
    "interpolate_transform",
    "lookat_up",
    "parse_transform",
    "rotation",
    "scaling",
    "transform_point",
    "translation",
]

F64 = torch.float64


class TransformError(ValueError):
    """A transform description is malformed; the message names the offending part."""


def translation(v: Sequence[float]) -> torch.Tensor:
    """(4,4) translation by ``v``."""
    m = torch.eye(4, dtype=F64)
    m[:3, 3] = torch.as_tensor(v, dtype=F64)
    return m


def scaling(s: float | Sequence[float]) -> torch.Tensor:
    """(4,4) scale by a number or by ``(sx, sy, sz)``."""
    v = torch.as_tensor(s, dtype=F64).expand(3) if not isinstance(s, Sequence) else torch.as_tensor(s, dtype=F64)
    return torch.diag(torch.cat([v, torch.ones(1, dtype=F64)]))


def rotation(axis: Sequence[float], angle_deg: float) -> torch.Tensor:
    """(4,4) right-handed rotation by ``angle_deg`` degrees about ``axis`` (Rodrigues' formula).

    Example:
        >>> r = rotation([0, 0, 1], 90)
        >>> [round(x, 6) for x in (r[:3, :3] @ torch.tensor([1.0, 0, 0], dtype=torch.float64)).tolist()]
        [0.0, 1.0, 0.0]
    """
    a = torch.as_tensor(axis, dtype=F64)
    if float(a.norm()) == 0:
        raise TransformError("rotate: axis is zero")
    x, y, z = (a / a.norm()).tolist()
    t = math.radians(angle_deg)
    c, s = math.cos(t), math.sin(t)
    m = torch.eye(4, dtype=F64)
    m[:3, :3] = torch.tensor(
        [
            [c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s],
            [y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s],
            [z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)],
        ],
        dtype=F64,
    )
    return m


def _vec(x: Any, n: int, what: str) -> list[float]:
    if isinstance(x, int | float) and not isinstance(x, bool):
        return [float(x)] * n
    if not isinstance(x, Sequence) or isinstance(x, str) or len(x) != n:
        raise TransformError(f"{what}: expected {n} numbers, got {x!r}")
    try:
        out = [float(v) for v in x]
    except (TypeError, ValueError):
        raise TransformError(f"{what}: expected {n} numbers, got {x!r}") from None
    if not all(math.isfinite(v) for v in out):
        raise TransformError(f"{what}: non-finite value in {x!r}")
    return out


def _matrix(x: Any, what: str) -> torch.Tensor:
    if not isinstance(x, Sequence) or len(x) != 4:
        raise TransformError(f"{what}: a matrix must be 4 rows of 4 numbers")
    return torch.tensor([_vec(row, 4, f"{what} row {i}") for i, row in enumerate(x)], dtype=F64)


def _lookat(x: Any, what: str) -> torch.Tensor:
    if not isinstance(x, dict) or set(x) - {"origin", "target", "up"} or not {"origin", "target"} <= set(x):
        raise TransformError(f"{what}: lookat needs 'origin' and 'target' (and optional 'up')")
    o, t = _vec(x["origin"], 3, f"{what}.origin"), _vec(x["target"], 3, f"{what}.target")
    up = _vec(x.get("up", [0, 1, 0]), 3, f"{what}.up")
    try:
        return look_at(torch.tensor(o, dtype=F64), torch.tensor(t, dtype=F64), torch.tensor(up, dtype=F64))
    except ValueError as exc:
        raise TransformError(f"{what}: {exc}") from None


def _rotate(x: Any, what: str) -> torch.Tensor:
    if not isinstance(x, dict) or set(x) != {"axis", "angle"}:
        raise TransformError(f"{what}: rotate needs {{'axis': [x, y, z], 'angle': degrees}}")
    return rotation(_vec(x["axis"], 3, f"{what}.axis"), _vec([x["angle"]], 1, f"{what}.angle")[0])


_OPS: dict[str, Callable[[Any, str], torch.Tensor]] = {
    "translate": lambda x, w: translation(_vec(x, 3, w)),
    "scale": lambda x, w: scaling(_vec(x, 3, w)),
    "rotate": _rotate,
    "matrix": _matrix,
    "lookat": _lookat,
}


def parse_transform(x: Any, what: str = "to_world") -> torch.Tensor:
    """A (4,4) float64 matrix from a 4x4 nested list or an ordered list of operations.

    Raises:
        TransformError: naming ``what`` (the key path) and the operation at fault.

    Example:
        >>> m = parse_transform([{"scale": 2}, {"translate": [1, 0, 0]}])
        >>> m[:3, 3].tolist(), m[0, 0].item()
        ([1.0, 0.0, 0.0], 2.0)
    """
    if (
        isinstance(x, Sequence)
        and len(x) == 4
        and all(isinstance(r, Sequence) and not isinstance(r, str | dict) for r in x)
    ):
        return _matrix(x, what)
    if isinstance(x, dict):
        x = [x]
    if not isinstance(x, Sequence) or isinstance(x, str):
        raise TransformError(f"{what}: expected a 4x4 matrix or a list of operations, got {x!r}")
    m = torch.eye(4, dtype=F64)
    for i, op in enumerate(x):
        if not isinstance(op, dict) or len(op) != 1:
            raise TransformError(f"{what}[{i}]: each operation is a dict with one key of {sorted(_OPS)}")
        ((name, arg),) = op.items()
        if name not in _OPS:
            raise TransformError(f"{what}[{i}]: unknown operation {name!r}; known: {', '.join(sorted(_OPS))}")
        m = _OPS[name](arg, f"{what}[{i}].{name}") @ m
    return m


def transform_point(m: torch.Tensor, p: Sequence[float]) -> list[float]:
    """The point ``p`` transformed by the (4,4) matrix ``m``, in float64.

    The result ``m @ [p, 1]`` is divided by its ``w`` unless ``w`` is 0 or 1.

    Example:
        >>> transform_point(parse_transform([{"scale": 2}, {"translate": [1, 0, 0]}]), [1, 1, 1])
        [3.0, 2.0, 2.0]
    """
    h = m.to(F64) @ torch.tensor([float(v) for v in p] + [1.0], dtype=F64)
    w = float(h[3])
    return (h[:3] / w).tolist() if w not in (0.0, 1.0) else h[:3].tolist()


def _cross(a: Sequence[float], b: Sequence[float]) -> list[float]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _coordinate_up(d: Sequence[float]) -> list[float]:
    """The first vector of Mitsuba 3's ``coordinate_system`` of the unit vector ``d``.

    This is the branchless orthonormal basis of Duff et al., "Building an Orthonormal Basis,
    Revisited" (JCGT 6(1), 2017).
    """
    sign = math.copysign(1.0, d[2])
    a = -1.0 / (sign + d[2])
    b = d[0] * d[1] * a
    return [1.0 + sign * d[0] * d[0] * a, sign * b, -sign * d[0]]


def lookat_up(origin: Sequence[float], target: Sequence[float], up: Sequence[float] | None = None) -> list[float]:
    """The ``up`` vector of a ``lookat`` operation, completed and checked as Mitsuba 3's XML reader does.

    Without ``up``, Mitsuba takes the first vector of ``coordinate_system(normalize(target - origin))``:
    a unit vector perpendicular to the viewing direction. The arithmetic is Python's float64 and the
    checks are exact (a zero direction, a zero cross product); :func:`parse_transform` applies
    ``look_at``'s tolerance when it builds the matrix.

    Args:
        origin: the eye position.
        target: the point looked at.
        up: the given up vector, or ``None`` for Mitsuba's default.

    Returns:
        ``up`` (as a new list) when given, else Mitsuba's default.

    Raises:
        TransformError: ``origin and target coincide``, or ``up is parallel to the viewing direction (or zero)``.

    Example:
        >>> up = lookat_up([1, 1, 1], [0, 0, 0])
        >>> abs(sum(up)) < 1e-12, abs(sum(u * u for u in up) - 1) < 1e-12
        (True, True)
    """
    d = [target[0] - origin[0], target[1] - origin[1], target[2] - origin[2]]
    if not any(d):
        raise TransformError("origin and target coincide")
    if up is None:
        n = math.sqrt(sum(x * x for x in d))
        return _coordinate_up([x / n for x in d] if n > 0 else d)
    if not any(_cross(up, d)):
        raise TransformError("up is parallel to the viewing direction (or zero)")
    return list(up)


def _decompose(m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``M = T R S``: translation (3,), rotation (3,3) and symmetric stretch (3,3), by polar decomposition."""
    a = m[:3, :3]
    u, sv, vh = torch.linalg.svd(a)
    r = u @ vh
    if float(torch.linalg.det(r)) < 0:  # a reflection: keep it in the stretch, not the rotation
        u = u.clone()
        u[:, -1] = -u[:, -1]
        sv = sv.clone()
        sv[-1] = -sv[-1]
        r = u @ vh
    stretch = vh.T @ torch.diag(sv) @ vh
    return m[:3, 3], r, stretch


def _quat(r: torch.Tensor) -> torch.Tensor:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    m = r.tolist()
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s]
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2
        q = [(m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s]
    elif m[1][1] > m[2][2]:
        s = math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2
        q = [(m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s]
    else:
        s = math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2
        q = [(m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s]
    t = torch.tensor(q, dtype=F64)
    return t / t.norm()


def _quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    w, x, y, z = q.tolist()
    return torch.tensor(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ],
        dtype=F64,
    )


def _slerp(q0: torch.Tensor, q1: torch.Tensor, t: float) -> torch.Tensor:
    dot = float((q0 * q1).sum())
    if dot < 0:  # the shorter way round
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + t * (q1 - q0)
        return q / q.norm()
    theta = math.acos(min(dot, 1.0))
    return (math.sin((1 - t) * theta) * q0 + math.sin(t * theta) * q1) / math.sin(theta)


def interpolate_transform(m0: torch.Tensor, m1: torch.Tensor, t: float) -> torch.Tensor:
    """Interpolate two affine (4,4) transforms: translation and stretch linearly, rotation by slerp.

    This is the decomposition of Shoemake and Duff, "Matrix animation and polar decomposition"
    (Graphics Interface 1992), as pbrt-v4's ``AnimatedTransform`` uses it.

    Example:
        >>> m = interpolate_transform(rotation([0, 0, 1], 0), rotation([0, 0, 1], 90), 0.5)
        >>> round(math.degrees(math.atan2(float(m[1, 0]), float(m[0, 0]))), 6)
        45.0
    """
    t0, r0, s0 = _decompose(m0)
    t1, r1, s1 = _decompose(m1)
    out = torch.eye(4, dtype=F64)
    out[:3, :3] = _quat_to_matrix(_slerp(_quat(r0), _quat(r1), t)) @ ((1 - t) * s0 + t * s1)
    out[:3, 3] = (1 - t) * t0 + t * t1
    return out
