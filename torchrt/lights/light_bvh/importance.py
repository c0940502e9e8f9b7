"""The importance of a light BVH node at a shading point, and the SAOH cost of a cluster.

A node of the tree is one row of a feature table (the columns below): its bounding sphere, the
axis and half-angle of its orientation cone, its emission spread, power and two-sidedness, and
its distance clamp. :func:`_importance` is pbrt-v4's ``LightBounds::Importance`` of such rows:
power over the squared distance (the distance to the node's centre clamped below by a fraction
``distance_clamp`` of its half-diagonal, 0.3 by default: see
:meth:`~torchrt.lights.light_bvh.tree.LightBVH.build`), times the cosine of the smallest angle
between the emission cone and the shading point as seen from the node's bounding sphere (zero
beyond ``theta_o + theta_e``), times the same bound on the cosine with the surface normal
(skipped for a zero normal, e.g. a point in a medium). :func:`_saoh_cost` is the surface area
orientation heuristic's cost of a cluster, ``phi * M_A * M_Omega``.

References:
    A. Conty Estevez, C. Kulla, "Importance Sampling of Many Lights with Adaptive Tree
    Splitting", Proc. ACM Comput. Graph. Interact. Tech. 1(2) (HPG 2018): the SAOH and the
    importance.
    pbrt-v4, ``LightBounds::Importance`` (``src/pbrt/lights.cpp``) and
    ``BVHLightSampler::EvaluateCost`` (``src/pbrt/lightsamplers.h``).
"""

from __future__ import annotations

import math

import torch

from torchrt.lights.light_bvh.bounds import _orientation_measure

F64 = torch.float64
#: The largest float64 below 1: uniforms are clamped to ``[0, 1)``.
_ONE_MINUS_EPS = 1.0 - 2.0**-53
#: Weight of the half-perimeter squared in ``M_A`` (keeps collinear or coplanar clusters apart).
_AREA_EPS = 1e-3
# Columns of the per-node feature table.
_C, _R, _W, _COS_O, _SIN_O, _COS_E, _PHI, _TWO, _CLAMP2 = slice(0, 3), 3, slice(4, 7), 7, 8, 9, 10, 11, 12
_NUM_FEAT = 13


def _node_table(
    lo: torch.Tensor,
    hi: torch.Tensor,
    axis: torch.Tensor,
    theta_o: torch.Tensor,
    cos_e: torch.Tensor,
    power: torch.Tensor,
    two_sided: torch.Tensor,
    distance_clamp: float,
) -> torch.Tensor:
    """The (M,13) feature table of ``M`` nodes (the columns above), read by :func:`_importance`.

    From the nodes' boxes ``lo``, ``hi`` (M,3), cone axes (M,3), cone half-angles ``theta_o``,
    spread cosines ``cos_e``, powers and two-sided flags (M,) (1.0 or 0.0), and the build's
    ``distance_clamp``; a half-angle of pi or more is stored as the whole sphere.
    """
    full = theta_o >= math.pi
    feat = torch.zeros(lo.shape[0], _NUM_FEAT, dtype=F64, device=lo.device)
    feat[:, _C] = 0.5 * (lo + hi)
    feat[:, _R] = 0.5 * (hi - lo).norm(dim=1)
    feat[:, _W] = axis
    feat[:, _COS_O] = torch.where(full, -1.0, torch.cos(theta_o))
    feat[:, _SIN_O] = torch.where(full, 0.0, torch.sin(theta_o).clamp(min=0))
    feat[:, _COS_E] = cos_e
    feat[:, _PHI] = power
    feat[:, _TWO] = two_sided
    feat[:, _CLAMP2] = (distance_clamp * feat[:, _R]) ** 2
    return feat


def _saoh_cost(
    power: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor, theta_o: torch.Tensor, theta_e: torch.Tensor
) -> torch.Tensor:
    """``phi * M_A * M_Omega`` with ``M_A`` the box area plus a small half-perimeter term."""
    ext = (hi - lo).clamp(min=0)
    area = 2 * (ext[..., 0] * ext[..., 1] + ext[..., 1] * ext[..., 2] + ext[..., 2] * ext[..., 0])
    area = area + _AREA_EPS * ext.sum(-1) ** 2
    return power * area * _orientation_measure(theta_o, theta_e)


def _importance(feat: torch.Tensor, p: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
    """pbrt-v4 ``LightBounds::Importance`` of nodes ``feat`` (..., F) at points ``p`` and normals ``n`` (..., 3).

    ``phi cos(theta') / d^2`` where ``theta' = max(0, theta_w - theta_o - theta_b)``, ``theta_w`` is
    the angle between the cone axis and the direction from the node's centre to ``p`` (its
    absolute cosine for two-sided emitters), ``theta_b`` the half-angle of the node's bounding
    sphere seen from ``p`` (pi inside it), zero once ``theta' >= theta_o + theta_e``; times
    ``cos(max(0, theta_i - theta_b))`` with ``theta_i`` the angle to the normal (``|cos|``, as in
    pbrt-v4), unless ``n`` is zero. ``d^2`` is clamped below by ``(alpha r)^2``, ``r`` the bounding
    radius (half the box diagonal) and ``alpha`` the build's ``distance_clamp``, stored per node.
    """
    centre, radius, axis = feat[..., _C], feat[..., _R], feat[..., _W]
    cos_o, sin_o, cos_e = feat[..., _COS_O], feat[..., _SIN_O], feat[..., _COS_E]
    v = p - centre
    dist2 = (v * v).sum(-1)
    r2 = radius * radius
    wi = v / dist2.sqrt().clamp(min=1e-300)[..., None]
    cos_w = (axis * wi).sum(-1)
    cos_w = torch.where(feat[..., _TWO] > 0.5, cos_w.abs(), cos_w).clamp(-1, 1)
    sin_w = (1 - cos_w * cos_w).clamp(min=0).sqrt()
    inside = dist2 <= r2
    cos_b = torch.where(inside, -1.0, (1 - r2 / dist2.clamp(min=1e-300)).clamp(min=0).sqrt())
    sin_b = (1 - cos_b * cos_b).clamp(min=0).sqrt()
    # cos and sin of max(0, theta_w - theta_o), then cos of max(0, that - theta_b).
    past_o = cos_w <= cos_o
    cos_x = torch.where(past_o, cos_w * cos_o + sin_w * sin_o, 1.0)
    sin_x = torch.where(past_o, sin_w * cos_o - cos_w * sin_o, 0.0)
    cos_p = torch.where(cos_x <= cos_b, cos_x * cos_b + sin_x * sin_b, 1.0)
    imp = feat[..., _PHI] * cos_p / torch.maximum(dist2, feat[..., _CLAMP2]).clamp(min=1e-100)
    imp = torch.where(cos_p > cos_e, imp, 0.0)
    cos_i = (wi * n).sum(-1).abs().clamp(max=1)
    sin_i = (1 - cos_i * cos_i).clamp(min=0).sqrt()
    cos_pi = torch.where(cos_i <= cos_b, cos_i * cos_b + sin_i * sin_b, 1.0)
    has_normal = (n != 0).any(-1)
    imp = torch.where(has_normal, imp * cos_pi, imp)
    return imp.clamp(min=0)


def _as_points(p: torch.Tensor, n: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
    """Shading points and normals in float64 (zero normals for ``n = None``)."""
    p = p.to(F64)
    return p, torch.zeros_like(p) if n is None else n.to(device=p.device, dtype=F64)
