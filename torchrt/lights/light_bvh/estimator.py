"""A toy estimator for comparing light selection: unoccluded point contributions and exact selection variances.

:func:`point_contributions` gives every light's unoccluded contribution ``phi_k max(0, cos_i)
cos_e / d_k^2`` from its centre, and :func:`selection_variance` the exact variance of the
one-light estimator ``f(L) / pmf(L)`` for a given selection pmf (a probability, unitless). They
compare the selection pmfs of the light BVH (Conty Estevez and Kulla 2018) and simpler
samplers without rendering (``benchmarks/bench_light_bvh.py``).
"""

from __future__ import annotations

import torch

from torchrt.lights.light_bvh.bounds import LightBounds
from torchrt.lights.light_bvh.importance import F64, _as_points

__all__ = ["point_contributions", "selection_variance"]


def point_contributions(bounds: LightBounds, p: torch.Tensor, n: torch.Tensor | None) -> torch.Tensor:
    """(N,K) unoccluded toy contributions ``phi_k max(0, cos_i) cos_e / d_k^2`` of every light's centre.

    ``cos_i`` is the cosine between ``n`` and the direction to the light (1 without a normal) and
    ``cos_e`` the emitter's cosine towards ``p`` (1 for spheres and points, ``max(0, cos)`` for
    one-sided emitters with ``cos_theta_o = 1``, ``|cos|`` two-sided). Infinite lights get their
    power. For variance comparisons of light selection (:func:`selection_variance`).
    """
    p, n = _as_points(p, n)
    centre = (0.5 * (bounds.lo + bounds.hi)).to(device=p.device, dtype=F64)
    v = centre[None] - p[:, None, :]
    d2 = (v * v).sum(-1).clamp(min=1e-12)
    wi = v / d2.sqrt()[..., None]
    has_n = (n != 0).any(-1, keepdim=True)
    cos_i = torch.where(has_n, (wi * n[:, None, :]).sum(-1).clamp(min=0), 1.0)
    axis = bounds.axis.to(device=p.device, dtype=F64)
    cos_l = -(wi * axis[None]).sum(-1)
    two = bounds.two_sided.to(p.device)[None]
    cos_l = torch.where(two, cos_l.abs(), cos_l.clamp(min=0))
    planar = (bounds.cos_theta_o.to(p.device) > 0.999)[None]
    cos_l = torch.where(planar, cos_l, 1.0)
    power = bounds.power.to(device=p.device, dtype=F64)[None]
    c = power * cos_i * cos_l / d2
    return torch.where(bounds.infinite.to(p.device)[None], power.expand_as(c), c)


def selection_variance(contrib: torch.Tensor, pmf: torch.Tensor) -> torch.Tensor:
    """Exact variance of ``f(L) / pmf(L)`` for one light ``L`` drawn with ``pmf``: ``sum f^2/pmf - (sum f)^2``.

    Args:
        contrib: (N,K) values ``f(k)``.
        pmf: (N,K) selection probabilities.

    Returns:
        (N,) variances (inf where a light with ``f != 0`` has pmf 0: the estimator is then biased).
    """
    contrib, pmf = contrib.to(F64), pmf.to(F64)
    ratio = torch.where(contrib != 0, contrib**2 / pmf, 0.0)
    return ratio.sum(1) - contrib.sum(1) ** 2
