"""Spatial and directional bounds of lights, and the cone maths of their orientation bounds.

Every bounded light is summarised by a :class:`LightBounds` record: a box, a cone of emission
normals of half-angle ``theta_o`` with a spread ``theta_e`` beyond it, a power ``phi``, and
whether it emits on both sides. A cluster of lights is bounded by the union of their boxes and
a cone holding all their cones (:func:`_group_cones` for a set, :func:`_cone_union` for two);
:func:`_orientation_measure` is the SAOH's measure ``M_Omega`` of the directions such a cone can
emit into.

References:
    A. Conty Estevez, C. Kulla, "Importance Sampling of Many Lights with Adaptive Tree
    Splitting", Proc. ACM Comput. Graph. Interact. Tech. 1(2) (HPG 2018): light bounds and the
    orientation measure.
    pbrt-v4, ``LightBounds`` and ``Union`` (``src/pbrt/lights.h/.cpp``); ``DirectionCone`` and
    its ``Union`` (``src/pbrt/util/vecmath.h``); ``BVHLightSampler::EvaluateCost``
    (``src/pbrt/lightsamplers.cpp``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

__all__ = ["LightBounds"]

_PI = math.pi


@dataclass(frozen=True)
class LightBounds:
    """Spatial and directional bounds of ``K`` lights (pbrt-v4 ``LightBounds``).

    Attributes:
        lo: (K,3) box minima (a point light has ``lo == hi``; ignored for infinite lights).
        hi: (K,3) box maxima.
        axis: (K,3) unit emission axis (the cone's centre).
        cos_theta_o: (K,) cosine of the normal cone's half-angle: 1 for a one-sided planar
            emitter, -1 (the whole sphere) for spheres and points.
        cos_theta_e: (K,) cosine of the emission spread beyond ``theta_o``: ``cos(pi/2) = 0``
            for area lights and points.
        power: (K,) emitted power ``phi`` (>= 0; zero-power lights are never chosen).
        two_sided: (K,) bool, the emitter emits on both sides of its axis.
        infinite: (K,) bool, an environment light (no bounds; sampled apart from the tree).
    """

    lo: torch.Tensor
    hi: torch.Tensor
    axis: torch.Tensor
    cos_theta_o: torch.Tensor
    cos_theta_e: torch.Tensor
    power: torch.Tensor
    two_sided: torch.Tensor
    infinite: torch.Tensor

    def __post_init__(self) -> None:
        k = self.power.shape[0] if self.power.ndim == 1 else -1
        for name in ("lo", "hi", "axis"):
            if tuple(getattr(self, name).shape) != (k, 3):
                raise ValueError(
                    f"LightBounds.{name} must be (K,3) with K = len(power), got {list(getattr(self, name).shape)}"
                )
        for name in ("cos_theta_o", "cos_theta_e", "two_sided", "infinite"):
            if tuple(getattr(self, name).shape) != (k,):
                raise ValueError(
                    f"LightBounds.{name} must be (K,) with K = len(power), got {list(getattr(self, name).shape)}"
                )

    @property
    def count(self) -> int:
        """Number of lights ``K``."""
        return int(self.power.shape[0])

    def to(self, device: torch.device | str) -> LightBounds:
        """Copy the tensors to ``device``."""
        return LightBounds(*(getattr(self, f).to(device) for f in self.__dataclass_fields__))

    @staticmethod
    def _make(lo, hi, axis, cos_o, cos_e, power, two_sided=None, infinite=None) -> LightBounds:
        k = power.shape[0]
        dev = power.device
        none = torch.zeros(k, dtype=torch.bool, device=dev)
        two = none if two_sided is None else two_sided
        return LightBounds(lo, hi, axis, cos_o, cos_e, power, two, none if infinite is None else infinite)

    @staticmethod
    def points(position: torch.Tensor, power: torch.Tensor) -> LightBounds:
        """Isotropic point lights: a degenerate box, the whole sphere of directions."""
        k, f, dev = position.shape[0], position.dtype, position.device
        z = torch.tensor([0.0, 0.0, 1.0], dtype=f, device=dev).expand(k, 3)
        return LightBounds._make(position, position, z, -torch.ones(k, dtype=f, device=dev),
                                 torch.zeros(k, dtype=f, device=dev), power.to(f))  # fmt: skip

    @staticmethod
    def spheres(center: torch.Tensor, radius: torch.Tensor, power: torch.Tensor) -> LightBounds:
        """Spherical area lights (emitting outwards in every direction)."""
        k, f, dev = center.shape[0], center.dtype, center.device
        r = radius.to(f)[:, None]
        z = torch.tensor([0.0, 0.0, 1.0], dtype=f, device=dev).expand(k, 3)
        return LightBounds._make(center - r, center + r, z, -torch.ones(k, dtype=f, device=dev),
                                 torch.zeros(k, dtype=f, device=dev), power.to(f))  # fmt: skip

    @staticmethod
    def triangles(
        v0: torch.Tensor,
        v1: torch.Tensor,
        v2: torch.Tensor,
        power: torch.Tensor,
        two_sided: bool | torch.Tensor = False,
    ) -> LightBounds:
        """Triangle area lights, emitting about their normal ``(v1 - v0) x (v2 - v0)`` (both sides if ``two_sided``)."""
        k, f, dev = v0.shape[0], v0.dtype, v0.device
        normal = torch.nn.functional.normalize(torch.linalg.cross(v1 - v0, v2 - v0, dim=1), dim=1)
        verts = torch.stack([v0, v1, v2], 1)
        ts = torch.as_tensor(two_sided, dtype=torch.bool, device=dev).expand(k).clone()
        return LightBounds._make(verts.amin(1), verts.amax(1), normal, torch.ones(k, dtype=f, device=dev),
                                 torch.zeros(k, dtype=f, device=dev), power.to(f), ts)  # fmt: skip

    @staticmethod
    def infinite_lights(power: torch.Tensor) -> LightBounds:
        """Environment lights (``power`` only decides whether each can be chosen: > 0)."""
        k, f, dev = power.shape[0], power.dtype, power.device
        zero = torch.zeros(k, 3, dtype=f, device=dev)
        z = torch.tensor([0.0, 0.0, 1.0], dtype=f, device=dev).expand(k, 3)
        ones = torch.ones(k, dtype=f, device=dev)
        inf = torch.ones(k, dtype=torch.bool, device=dev)
        return LightBounds._make(zero, zero, z, -ones, 0 * ones, power, infinite=inf)

    @staticmethod
    def cat(*parts: LightBounds) -> LightBounds:
        """Concatenate light sets (indices follow the order of ``parts``)."""
        f = parts[0].lo.dtype
        fields = LightBounds.__dataclass_fields__
        return LightBounds(*(torch.cat([getattr(p, n).to(f) if getattr(p, n).is_floating_point() else getattr(p, n)
                                        for p in parts]) for n in fields))  # fmt: skip


def _angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Angle between unit vectors (atan2 of the cross and dot products: accurate near 0 and pi)."""
    return torch.atan2(torch.linalg.cross(a, b, dim=-1).norm(dim=-1), (a * b).sum(-1))


def _normalize_or(v: torch.Tensor, fallback: torch.Tensor) -> torch.Tensor:
    """``v / |v|``, or ``fallback`` where ``v`` (a sum of unit vectors) nearly cancels."""
    norm = v.norm(dim=-1, keepdim=True)
    return torch.where(norm > 1e-9, v / norm.clamp(min=1e-300), fallback)


def _group_cones(
    key: torch.Tensor, n: int, w: torch.Tensor, theta: torch.Tensor, fallback: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A bounding cone of the member cones of each of ``n`` groups.

    The axis is the normalised sum of the member axes (``fallback`` where it cancels) and the
    half-angle the largest ``angle(axis, w_i) + theta_i`` (clamped to pi): every member cone lies
    inside. pbrt-v4 merges cones pairwise (``Union(DirectionCone, DirectionCone)``); a max over the
    members is the same bound for a set and reduces with one scatter.

    Returns:
        ``(axis_sum (n,3), axis (n,3), theta (n,))``; empty groups get theta 0.
    """
    axis_sum = torch.zeros(n, 3, dtype=w.dtype, device=w.device).index_add_(0, key, w)
    axis = _normalize_or(axis_sum, fallback)
    spread = _angle(axis[key], w) + theta
    th = torch.zeros(n, dtype=w.dtype, device=w.device).scatter_reduce_(0, key, spread, "amax", include_self=False)
    return axis_sum, axis, th.clamp(max=_PI)


def _cone_union(
    wa: torch.Tensor, tha: torch.Tensor, wb: torch.Tensor, thb: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The cone bounding two cones ``(axis, half-angle)``, lane by lane (pbrt-v4 ``Union(DirectionCone, ...)``).

    If one cone holds the other, the larger; else the half-angle ``(theta_a + theta_d + theta_b) / 2``
    about ``a``'s axis turned towards ``b``'s by ``theta_o - theta_a`` (the whole sphere from pi on).
    A half-angle of ``-inf`` marks an empty cone.
    """
    empty_a, empty_b = tha == -math.inf, thb == -math.inf
    d = _angle(wa, wb)
    b_in_a = (d + thb).clamp(max=_PI) <= tha
    a_in_b = (d + tha).clamp(max=_PI) <= thb
    th = (tha + d + thb) / 2
    perp = wb - (wa * wb).sum(-1, keepdim=True) * wa
    perp_len = perp.norm(dim=-1, keepdim=True)
    turn = (th - tha)[..., None]
    w = torch.cos(turn) * wa + torch.sin(turn) * perp / perp_len.clamp(min=1e-300)
    whole = (th >= _PI) | (perp_len[..., 0] <= 1e-12)
    w, th = torch.where(whole[..., None], wa, w), torch.where(whole, _PI, th)
    w = torch.where(b_in_a[..., None], wa, torch.where(a_in_b[..., None], wb, w))
    th = torch.where(b_in_a, tha, torch.where(a_in_b, thb, th))
    w = torch.where(empty_a[..., None], wb, torch.where(empty_b[..., None], wa, w))
    th = torch.where(empty_a, thb, torch.where(empty_b, tha, th))
    return w, th


def _orientation_measure(theta_o: torch.Tensor, theta_e: torch.Tensor) -> torch.Tensor:
    """``M_Omega``: the solid-angle measure of the directions a cone ``(theta_o, theta_e)`` emits into.

    ``2 pi (1 - cos theta_o) + pi/2 (2 theta_w sin theta_o - cos(theta_o - 2 theta_w) - 2 theta_o sin
    theta_o + cos theta_o)`` with ``theta_w = min(theta_o + theta_e, pi)`` (Conty Estevez and Kulla
    2018; pbrt-v4 ``EvaluateCost``).
    """
    theta_w = (theta_o + theta_e).clamp(max=_PI)
    cos_o, sin_o = torch.cos(theta_o), torch.sin(theta_o).clamp(min=0)
    return 2 * _PI * (1 - cos_o) + _PI / 2 * (
        2 * theta_w * sin_o - torch.cos(theta_o - 2 * theta_w) - 2 * theta_o * sin_o + cos_o
    )
