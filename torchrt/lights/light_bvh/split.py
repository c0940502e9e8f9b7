"""Adaptive tree splitting of the light BVH: several lights per shading point, one below each node of a cut.

:func:`sample_split` adds the adaptive tree splitting of the paper (which pbrt-v4 leaves out):
from the root, a node whose error measure at the shading point exceeds a threshold is split,
both children being kept, until ``max_lights`` nodes are held; below each kept node one
stochastic descent picks one light. The estimator ``sum_j f(light_j) / pmf_j`` over the kept
nodes is unbiased. The error measure is the paper's: the variance of ``e * g`` for the emitted
power ``e`` of the node's lights (its mean and variance are stored per node) and the inverse
squared distance ``g`` for distances uniform in ``[d - r, d + r]`` (``r`` the node's
bounding-sphere radius), ``E[g] = 1 / (ab)``, ``V[g] = (b - a)^2 / (3 a^3 b^3)``, ``sigma^2 =
V[e] V[g] + V[e] E[g]^2 + E[e]^2 V[g]``, remapped to ``1 - (1 + sigma)^(-1/4)`` in ``[0, 1)``
(distances in units of the root's bounding-sphere diameter, powers in units of the mean light
power), and 1 for a shading point inside the node's bounding sphere.

Every pmf here is a probability (unitless): the chance that the light is the one selected in
its slot.

References:
    A. Conty Estevez, C. Kulla, "Importance Sampling of Many Lights with Adaptive Tree
    Splitting", Proc. ACM Comput. Graph. Interact. Tech. 1(2) (HPG 2018): adaptive tree
    splitting (eqs. 8-10).
"""

from __future__ import annotations

import torch

from torchrt.lights.light_bvh import native
from torchrt.lights.light_bvh.estimator import selection_variance
from torchrt.lights.light_bvh.importance import _C, _ONE_MINUS_EPS, _R, F64, _as_points, _importance

__all__ = ["DEFAULT_MAX_SPLIT_LIGHTS", "DEFAULT_SPLIT_THRESHOLD", "Splitting", "sample_split", "split_cut",
           "split_error", "split_pmf", "split_variance"]  # fmt: skip

_GOLDEN = 0.6180339887498949
#: Defaults of :func:`sample_split`, chosen with ``benchmarks/bench_light_bvh.py``.
DEFAULT_SPLIT_THRESHOLD = 0.9
DEFAULT_MAX_SPLIT_LIGHTS = 8


class Splitting:
    """Adaptive splitting, the part of :class:`~torchrt.lights.light_bvh.tree.LightBVH` that lives here.

    ``LightBVH`` inherits these methods; they use its arrays and its descent (``sample``, ``pmf``,
    ``_descend``, ``_walk_up``), so this module needs no import of the tree.
    """

    def split_error(self, node: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
        """The paper's splitting error of nodes ``node`` (...) at points ``p`` (..., 3), in ``[0, 1]``.

        ``1 - (1 + sigma)^(-1/4)`` with ``sigma^2 = V[e] V[g] + V[e] E[g]^2 + E[e]^2 V[g]``
        (Conty Estevez and Kulla 2018, eqs. 8-10; distances over the scene scale, powers over
        the mean power); 1 where ``p`` is inside the node's bounding sphere.
        """
        feat = self.feat[node]
        d = (p.to(F64) - feat[..., _C]).norm(dim=-1) / self.scale
        r = feat[..., _R] / self.scale
        a, b = d - r, d + r
        inside = a <= 0
        a, b = a.clamp(min=1e-150), b.clamp(min=1e-150)
        e_g = 1 / (a * b)
        v_g = (b - a) ** 2 / (3 * a**3 * b**3)
        e_e = self.power_mean[node] / self.power_scale
        v_e = self.power_var[node] / self.power_scale**2
        sigma = (v_e * v_g + v_e * e_g**2 + e_e**2 * v_g).clamp(min=0).sqrt()
        err = 1 - (1 + sigma) ** -0.25
        return torch.where(inside | ~torch.isfinite(err), 1.0, err)

    def split_cut(
        self,
        p: torch.Tensor,
        n: torch.Tensor | None,
        threshold: float = DEFAULT_SPLIT_THRESHOLD,
        max_lights: int = DEFAULT_MAX_SPLIT_LIGHTS,
    ) -> torch.Tensor:
        """The nodes that :func:`sample_split` descends from: (N, max_lights) int64, -1 for unused slots.

        Breadth first from the root: every held internal node whose :func:`split_error` exceeds
        ``threshold`` asks to be replaced by its two children; requests are granted in order of
        decreasing error while slots are free. Children with zero importance are dropped (they
        would never be chosen). The cut depends on ``(p, n)`` only, not on the uniforms.
        """
        p, n = _as_points(p, n)
        if native.usable(p, slots=max_lights):
            return native.split_cut(self, p, n, threshold, max_lights)
        num, m = p.shape[0], max_lights
        dev = p.device
        slots = torch.full((num, m), -1, dtype=torch.int64, device=dev)
        if self.num_nodes == 0:
            return slots
        slots[:, 0] = torch.where(self._root_alive(p, n), 0, -1) if self.num_nodes == 1 else 0
        is_open = (slots >= 0) & (self.child[slots.clamp(min=0)] >= 0)
        cols = torch.arange(m, device=dev).expand(num, m)
        pe, ne = p[:, None, :].expand(num, m, 3), n[:, None, :].expand(num, m, 3)
        while bool(is_open.any()):
            err = torch.where(is_open, self.split_error(slots.clamp(min=0), pe), -1.0)
            want = is_open & (err > threshold)
            free = (slots < 0).sum(1, keepdim=True)
            rank = torch.empty_like(slots).scatter_(1, torch.argsort(err, dim=1, descending=True, stable=True), cols)
            granted = want & (rank < free)
            if not bool(granted.any()):
                break
            # The r-th granted request takes the r-th empty slot.
            empty = slots < 0
            empty_rank = torch.cumsum(empty.long(), 1) - 1
            slot_of_rank = torch.full((num, m + 1), m, dtype=torch.int64, device=dev)
            slot_of_rank.scatter_(1, torch.where(empty, empty_rank, m), cols)
            target = slot_of_rank.gather(1, torch.where(granted, rank, m))
            c0 = self.child[slots.clamp(min=0)]
            new = torch.where(granted, c0, slots)
            lane, col = granted.nonzero(as_tuple=True)
            new[lane, target[lane, col]] = c0[lane, col] + 1
            changed = granted.clone()
            changed[lane, target[lane, col]] = True
            # Drop children that cannot be chosen (zero importance).
            imp = _importance(self.feat[new.clamp(min=0)], pe, ne)
            new = torch.where(changed & ~(imp > 0), -1, new)
            slots = new
            is_open = changed & (slots >= 0) & (self.child[slots.clamp(min=0)] >= 0)
        return slots

    def sample_split(
        self,
        p: torch.Tensor,
        n: torch.Tensor | None,
        u: torch.Tensor,
        threshold: float = DEFAULT_SPLIT_THRESHOLD,
        max_lights: int = DEFAULT_MAX_SPLIT_LIGHTS,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Up to ``max_lights`` lights per shading point by the paper's adaptive tree splitting.

        The tree part uses the nodes of :func:`split_cut` and one stochastic descent below each;
        with infinite lights, the first column holds one of them, chosen uniformly (the set of
        infinite lights is always "split" from the tree), so the tree gets ``max_lights - 1``
        slots; with ``max_lights == 1`` this is :meth:`~torchrt.lights.light_bvh.tree.LightBVH.sample`.
        ``sum_j mask f(light_j) / pmf_j`` is an unbiased estimate of ``sum_k f(k)`` for any ``f``
        that is zero where a light has zero importance.

        Args:
            p: (N,3) shading points.
            n: (N,3) normals (zeros or ``None``: no normal).
            u: (N,) uniforms, rotated by multiples of the golden ratio for the other slots (each
                stays uniform), or (N, max_lights) independent uniforms.
            threshold: split nodes whose error exceeds this (0 splits as far as slots allow, 1 never).
            max_lights: lights per lane (>= 1).

        Returns:
            ``(lights (N,M) int64, pmf (N,M) float64, mask (N,M) bool)``: ``pmf`` is the
            probability of the choice within its slot; unused slots have light -1, pmf 0, mask False.

        Raises:
            ValueError: ``max_lights < 1`` or a ``u`` of the wrong shape.
        """
        if max_lights < 1:
            raise ValueError(f"max_lights must be >= 1, got {max_lights}")
        p, n = _as_points(p, n)
        num, dev = p.shape[0], p.device
        u = u.to(device=dev, dtype=F64)
        if u.ndim == 1:
            u = torch.remainder(u[:, None] + _GOLDEN * torch.arange(max_lights, device=dev, dtype=F64), 1.0)
        if tuple(u.shape) != (num, max_lights):
            raise ValueError(f"u must be (N,) or (N, max_lights) = ({num}, {max_lights}), got {list(u.shape)}")
        u = u.clamp(0.0, _ONE_MINUS_EPS)
        n_inf = int(self.infinite_lights.numel())
        if max_lights == 1 or (n_inf and self.num_nodes == 0):
            light, pmf = self.sample(p, n, u[:, 0])
            light = torch.cat([light[:, None], torch.full((num, max_lights - 1), -1, dtype=torch.int64, device=dev)], 1)
            pmf = torch.cat([pmf[:, None], torch.zeros(num, max_lights - 1, dtype=F64, device=dev)], 1)
            return light, pmf, light >= 0
        lights = torch.full((num, max_lights), -1, dtype=torch.int64, device=dev)
        pmf = torch.zeros(num, max_lights, dtype=F64, device=dev)
        first = 0
        if n_inf:
            idx = (u[:, 0] * n_inf).long().clamp(0, n_inf - 1)  # a NaN uniform casts to any integer
            lights[:, 0], pmf[:, 0] = self.infinite_lights[idx], 1.0 / n_inf
            first = 1
        if self.num_nodes and native.usable(p, slots=max_lights - first):
            leaf, prob = native.sample_split_tree(self, p, n, u, first, threshold, max_lights - first)
            lights[:, first:] = torch.where(leaf >= 0, self.light[leaf.clamp(min=0)], -1)
            pmf[:, first:] = prob
        elif self.num_nodes:
            slots = self.split_cut(p, n, threshold, max_lights - first)
            lane, col = (slots >= 0).nonzero(as_tuple=True)
            leaf, prob = self._descend(slots[lane, col], p[lane], n[lane], u[lane, col + first])
            lights[lane, col + first] = torch.where(leaf >= 0, self.light[leaf.clamp(min=0)], -1)
            pmf[lane, col + first] = prob
        return lights, pmf, lights >= 0

    def split_pmf(
        self,
        p: torch.Tensor,
        n: torch.Tensor | None,
        light: torch.Tensor,
        threshold: float = DEFAULT_SPLIT_THRESHOLD,
        max_lights: int = DEFAULT_MAX_SPLIT_LIGHTS,
    ) -> torch.Tensor:
        """Probability that :func:`sample_split` at ``(p, n)`` puts ``light`` in its slot (0 if it never can).

        The cut's nodes partition the tree's lights that can be chosen, so each light belongs to at
        most one slot: its pmf is the product of the child probabilities from that slot's node down
        to its leaf. An infinite light's is ``1 / n_inf`` (its slot always holds one of them). This
        is the light strategy's selection probability in the MIS weight of a BSDF-sampled ray that
        hits ``light``: with splitting, the light strategy draws one sample per slot, and only the
        slot that holds ``light`` can produce its direction. With ``max_lights == 1`` it is
        :meth:`~torchrt.lights.light_bvh.tree.LightBVH.pmf`.

        Args:
            p: (N,3) shading points.
            n: (N,3) normals (zeros or ``None``: no normal).
            light: (N,) int64 light indices (-1: none).
            threshold: as for :func:`sample_split`.
            max_lights: as for :func:`sample_split`.

        Returns:
            (N,) float64 probabilities (unitless).
        """
        p, n = _as_points(p, n)
        n_inf = int(self.infinite_lights.numel())
        if max_lights == 1 or (n_inf and self.num_nodes == 0):
            return self.pmf(p, n, light)
        light = light.to(p.device).reshape(-1)
        valid = (light >= 0) & (light < self.num_lights)
        li = torch.where(valid, light, 0)
        out = torch.zeros(light.shape, dtype=F64, device=p.device)
        if n_inf:
            is_inf = torch.zeros(self.num_lights, dtype=torch.bool, device=p.device)
            is_inf[self.infinite_lights] = True
            out = torch.where(valid & is_inf[li], 1.0 / n_inf, out)
        if self.num_nodes == 0:
            return out
        node = self.leaf_of_light[li]
        act = (valid & (node >= 0)).nonzero().flatten()
        if act.numel() == 0:
            return out
        if native.usable(p, slots=max_lights - (1 if n_inf else 0)):
            m = max_lights - (1 if n_inf else 0)
            out[act] = native.split_pmf_tree(self, node[act], p[act], n[act], threshold, m)
            return out
        cut = self.split_cut(p[act], n[act], threshold, max_lights - (1 if n_inf else 0))
        out[act] = self._walk_up(node[act], p[act], n[act], cut)
        return out

    def split_variance(
        self,
        p: torch.Tensor,
        n: torch.Tensor | None,
        contrib: torch.Tensor,
        threshold: float = DEFAULT_SPLIT_THRESHOLD,
        max_lights: int = DEFAULT_MAX_SPLIT_LIGHTS,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Exact variance of the splitting estimator ``sum_j f(light_j) / pmf_j`` with independent slot uniforms.

        Args:
            p: (N,3) shading points.
            n: (N,3) normals (zeros or ``None``: no normal).
            contrib: (N,K) the values ``f(k)`` of every light.
            threshold: as for :func:`sample_split`.
            max_lights: as for :func:`sample_split`.

        Returns:
            ``(variance (N,), lights_used (N,))``: the variance is the sum over the cut's nodes of
            the one-sample variance within each node; ``lights_used`` counts the occupied slots.
        """
        p, n = _as_points(p, n)
        contrib = contrib.to(F64)
        num = p.shape[0]
        n_inf = int(self.infinite_lights.numel())
        var = torch.zeros(num, dtype=F64, device=p.device)
        used = torch.zeros(num, dtype=F64, device=p.device)
        if max_lights == 1 or (n_inf and self.num_nodes == 0):
            return selection_variance(contrib, self.pmf_all(p, n)), torch.ones(num, dtype=F64, device=p.device)
        if n_inf:
            c_inf = contrib[:, self.infinite_lights]
            var = var + n_inf * (c_inf**2).sum(1) - c_inf.sum(1) ** 2
            used = used + 1
            max_lights -= 1
        if self.num_nodes:
            slots = self.split_cut(p, n, threshold, max_lights)
            prob = self.node_probabilities(p, n)
            c = contrib[:, self.order]
            leaf_prob = prob[:, self.leaf_of_light[self.order]]
            ratio = torch.where(c != 0, c**2 / leaf_prob, 0.0)  # inf where a light with f != 0 has pmf 0
            zero = torch.zeros(num, 1, dtype=F64, device=p.device)
            s1, s2 = torch.cat([zero, torch.cumsum(c, 1)], 1), torch.cat([zero, torch.cumsum(ratio, 1)], 1)
            ok = slots >= 0
            sl = slots.clamp(min=0)
            a, b = self.start[sl], self.start[sl] + self.count[sl]
            sum1 = s1.gather(1, b) - s1.gather(1, a)
            sum2 = s2.gather(1, b) - s2.gather(1, a)
            p_node = prob.gather(1, sl)
            per_node = torch.where(ok, p_node * sum2 - sum1**2, 0.0)
            var = var + per_node.sum(1)
            used = used + ok.sum(1).to(F64)
        return var, used


# The methods as functions of a tree: ``split.sample_split(bvh, ...)`` is ``bvh.sample_split(...)``.
split_error = Splitting.split_error
split_cut = Splitting.split_cut
sample_split = Splitting.sample_split
split_pmf = Splitting.split_pmf
split_variance = Splitting.split_variance
