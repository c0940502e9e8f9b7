"""The flattened light BVH and its stochastic descent: sampling a light, and the pmf of a light.

:meth:`LightBVH.sample` descends the tree once per lane with one uniform, rescaled after every
choice (the remapped uniform of pbrt's ``SampleDiscrete``), choosing each child with probability
proportional to its importance at the shading point
(:func:`~torchrt.lights.light_bvh.importance._importance`, pbrt-v4's
``LightBounds::Importance``). :meth:`LightBVH.pmf` recomputes the probability of a given light
by walking from its leaf to the root.

Infinite lights (``LightBounds.infinite``) have no bounds: as in pbrt-v4's ``BVHLightSampler``
they are chosen with probability ``p_inf = n_inf / (n_inf + 1)`` (``1`` when the tree is empty),
uniformly among themselves, and the tree's pmfs are scaled by ``1 - p_inf``. (pbrt-v4 rescales
the uniform with ``u * p_inf`` where ``u / p_inf`` is meant, so that with two or more infinite
lights only the first is ever drawn; here ``u / p_inf``.) Zero-power lights are left out of the
tree and are never chosen (pmf 0), infinite ones included.

Every pmf here is a probability (unitless): the chance that the light is the one selected. It
multiplies the light's own solid-angle or area density to give the sample's full density.

References:
    A. Conty Estevez, C. Kulla, "Importance Sampling of Many Lights with Adaptive Tree
    Splitting", Proc. ACM Comput. Graph. Interact. Tech. 1(2) (HPG 2018).
    pbrt-v4, ``BVHLightSampler``, ``BVHLightSampler::Sample`` and ``BVHLightSampler::PDF``
    (``src/pbrt/lightsamplers.h/.cpp``); ``SampleDiscrete`` (``src/pbrt/util/sampling.h``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from torchrt.lights.light_bvh import native
from torchrt.lights.light_bvh.bounds import LightBounds
from torchrt.lights.light_bvh.build import DEFAULT_BUCKETS, DEFAULT_DISTANCE_CLAMP, DEFAULT_MAX_DEPTH, build_fields
from torchrt.lights.light_bvh.importance import _NUM_FEAT, _ONE_MINUS_EPS, F64, _as_points, _importance
from torchrt.lights.light_bvh.split import Splitting

__all__ = ["LightBVH"]


@dataclass(frozen=True)
class LightBVH(Splitting):
    """A flattened binary light BVH with one light per leaf, nodes in breadth-first order.

    Adaptive splitting (``split_cut``, ``sample_split``, ``split_pmf``, ``split_variance``,
    ``split_error``) comes from :class:`~torchrt.lights.light_bvh.split.Splitting`.

    Node ``i`` is internal when ``child[i] >= 0``; its children are ``child[i]`` and
    ``child[i] + 1``. The lights under node ``i`` are ``order[start[i] : start[i] + count[i]]``.

    Attributes:
        feat: (M,13) float64 node table: centre (3), bounding radius, cone axis (3),
            ``cos theta_o``, ``sin theta_o``, ``cos theta_e``, power, two-sided flag, and the
            squared distance clamp.
        lo: (M,3) float64 node box minima.
        hi: (M,3) float64 node box maxima.
        child: (M,) int64 first child, -1 at leaves.
        parent: (M,) int64 parent, -1 at the root.
        light: (M,) int64 light index at leaves, -1 inside.
        start: (M,) int64 first slot of the node's lights in ``order``.
        count: (M,) int64 number of lights under the node.
        power_mean: (M,) float64 mean light power under the node (for splitting).
        power_var: (M,) float64 variance of those powers.
        order: (Kt,) int64 light indices in leaf order.
        leaf_of_light: (K,) int64 leaf of every light (-1 for infinite and zero-power lights).
        infinite_lights: (n_inf,) int64 indices of the infinite lights with power > 0.
        num_lights: ``K``, all lights including infinite and zero-power ones.
        level_offsets: first node of every level, then the node count.
        scale: diameter of the root's bounding sphere (1 if it is a point).
        power_scale: mean power of the tree's lights.
    """

    feat: torch.Tensor
    lo: torch.Tensor
    hi: torch.Tensor
    child: torch.Tensor
    parent: torch.Tensor
    light: torch.Tensor
    start: torch.Tensor
    count: torch.Tensor
    power_mean: torch.Tensor
    power_var: torch.Tensor
    order: torch.Tensor
    leaf_of_light: torch.Tensor
    infinite_lights: torch.Tensor
    num_lights: int
    level_offsets: tuple[int, ...]
    scale: float
    power_scale: float

    @property
    def num_nodes(self) -> int:
        """Number of tree nodes ``M`` (0 for an empty tree)."""
        return int(self.child.shape[0])

    @property
    def depth(self) -> int:
        """Number of levels."""
        return len(self.level_offsets) - 1

    @property
    def p_infinite(self) -> float:
        """Probability of choosing an infinite light: ``n_inf / (n_inf + 1)``, or 1 with an empty tree."""
        n_inf = int(self.infinite_lights.numel())
        return n_inf / (n_inf + (1 if self.num_nodes else 0)) if n_inf else 0.0

    def to(self, device: torch.device | str) -> LightBVH:
        """Copy the tensors to ``device``."""
        kw = {f: getattr(self, f) for f in self.__dataclass_fields__}
        return LightBVH(**{f: v.to(device) if isinstance(v, torch.Tensor) else v for f, v in kw.items()})

    @staticmethod
    def build(
        bounds: LightBounds,
        buckets: int = DEFAULT_BUCKETS,
        max_depth: int = DEFAULT_MAX_DEPTH,
        distance_clamp: float = DEFAULT_DISTANCE_CLAMP,
    ) -> LightBVH:
        """Build the tree over the bounded lights with positive power (binned SAOH, level by level).

        Each node with two or more lights is split at the cheapest of ``buckets - 1`` bucket
        boundaries along each of the three axes of its centroid bounds, by the cost
        ``Kr (phi_L M_A,L M_Omega,L + phi_R M_A,R M_Omega,R)`` (pbrt-v4 ``EvaluateCost``; ``Kr`` is
        the node's longest extent over its extent along the axis). Nodes whose centroids all
        coincide are halved; a split that would make the tree deeper than ``max_depth`` is
        replaced by a median split along the longest centroid axis.

        Args:
            bounds: the lights' bounds (any float dtype; the tree is float64 on their device).
            buckets: SAOH buckets per axis (2 to 64; deep levels with few lights per node use fewer).
            max_depth: deepest tree allowed (8 to 64; >= log2 of the light count).
            distance_clamp: the importance's distance to a node's centre is clamped below by this
                fraction of its bounding radius (0 to 1). pbrt-v4 clamps ``d^2`` by the
                half-diagonal's length ``r`` itself, which mixes units: the same scene scaled by
                0.01 or 100 samples worse than uniform or ~8x better than ``distance_clamp = 1``
                (a clamp at ``r``, scale-free). A scale-free ``0.3 r`` was best or near-best on the
                benchmark layouts (``benchmarks/bench_light_bvh.py``).

        Returns:
            The flattened :class:`LightBVH`.

        Raises:
            ValueError: bad options, or non-finite bounds or powers, or negative powers.

        Example:
            >>> lb = LightBounds.points(torch.rand(100, 3, dtype=torch.float64), torch.ones(100, dtype=torch.float64))
            >>> bvh = LightBVH.build(lb)
            >>> bvh.num_nodes, int(bvh.count[0])
            (199, 100)
        """
        return LightBVH(**build_fields(bounds, buckets, max_depth, distance_clamp))

    # ------------------------------------------------------------------------------------ queries
    def _child_importance(
        self, node: torch.Tensor, p: torch.Tensor, n: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Importances (A,2) of both children of internal nodes ``node`` (A,) at ``p``, ``n`` (A,3); first child."""
        c0 = self.child[node]
        feat = self.feat[torch.stack([c0, c0 + 1], 1)]
        return _importance(feat, p[:, None, :], n[:, None, :]), c0

    def _root_alive(self, p: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
        """Whether a one-leaf tree's light has importance (pbrt-v4 tests the root leaf)."""
        return _importance(self.feat[0].expand(p.shape[0], _NUM_FEAT), p, n) > 0

    def _descend(
        self, node: torch.Tensor, p: torch.Tensor, n: torch.Tensor, u: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One stochastic descent per lane from ``node`` (N,) to a leaf, with a remapped uniform.

        Returns:
            ``(leaf (N,), pmf (N,))``: leaf -1 and pmf 0 where both children of a node have zero
            importance; pmf is the probability of the leaf given the start node.
        """
        if native.usable(p):
            return native.descend(self, node, p, n, u)
        node = node.clone()
        u = u.clone()
        prob = torch.ones(node.shape, dtype=F64, device=node.device)
        act = (self.child[node] >= 0).nonzero().flatten()
        while act.numel() > 0:
            imp, c0 = self._child_importance(node[act], p[act], n[act])
            total = imp.sum(1)
            dead = ~(total > 0)
            p0 = imp[:, 0] / total.clamp(min=1e-300)
            ua = u[act]
            go1 = ((ua >= p0) & (imp[:, 1] > 0)) | ~(imp[:, 0] > 0)
            q = torch.where(go1, imp[:, 1], imp[:, 0]) / total.clamp(min=1e-300)
            u_next = torch.where(go1, (ua - p0) / (1 - p0).clamp(min=1e-300), ua / p0.clamp(min=1e-300))
            nxt = torch.where(dead, -1, c0 + go1.long())
            node[act] = nxt
            prob[act] = torch.where(dead, 0.0, prob[act] * q)
            u[act] = u_next.clamp(0.0, _ONE_MINUS_EPS)
            keep = ~dead
            act, nxt = act[keep], nxt[keep]
            act = act[self.child[nxt] >= 0]
        return node, prob

    def sample(self, p: torch.Tensor, n: torch.Tensor | None, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Choose one light per shading point (pbrt-v4 ``BVHLightSampler::Sample``).

        Args:
            p: (N,3) shading points.
            n: (N,3) surface normals (rows of zeros, or ``None``, for no normal).
            u: (N,) uniforms in ``[0, 1)``.

        Returns:
            ``(light (N,) int64, pmf (N,) float64)``: the light index (-1 where no light has any
            importance; pmf 0 there) and its probability of being chosen at ``p``.

        Example:
            >>> lb = LightBounds.points(torch.tensor([[0.0, 1, 0], [5, 1, 0]]), torch.tensor([1.0, 1.0]))
            >>> bvh = LightBVH.build(lb)
            >>> light, pmf = bvh.sample(torch.zeros(1, 3), torch.tensor([[0.0, 1, 0]]), torch.tensor([0.1]))
            >>> int(light[0]), round(float(pmf[0]), 3)
            (0, 0.993)
        """
        p, n = _as_points(p, n)
        u = u.to(device=p.device, dtype=F64).reshape(-1)
        num = u.shape[0]
        light = torch.full((num,), -1, dtype=torch.int64, device=p.device)
        pmf = torch.zeros(num, dtype=F64, device=p.device)
        p_inf = self.p_infinite
        n_inf = int(self.infinite_lights.numel())
        if n_inf:
            pick = u < p_inf
            idx = (u / p_inf * n_inf).long().clamp(max=n_inf - 1)
            light = torch.where(pick, self.infinite_lights[idx.clamp(min=0)], light)
            pmf = torch.where(pick, p_inf / n_inf, pmf)
        if self.num_nodes == 0:
            return light, pmf
        lanes = (u >= p_inf).nonzero().flatten() if n_inf else torch.arange(num, device=p.device)
        if lanes.numel() == 0:
            return light, pmf
        uf = ((u[lanes] - p_inf) / (1 - p_inf)).clamp(0.0, _ONE_MINUS_EPS)
        pl, nl = p[lanes], n[lanes]
        leaf, prob = self._descend(torch.zeros_like(lanes), pl, nl, uf)
        if self.num_nodes == 1:
            alive = self._root_alive(pl, nl)
            leaf, prob = torch.where(alive, leaf, -1), torch.where(alive, prob, 0.0)
        light[lanes] = torch.where(leaf >= 0, self.light[leaf.clamp(min=0)], -1)
        pmf[lanes] = prob * (1 - p_inf)
        return light, pmf

    def pmf(self, p: torch.Tensor, n: torch.Tensor | None, light: torch.Tensor) -> torch.Tensor:
        """Probability that :meth:`sample` at ``(p, n)`` picks ``light`` (pbrt-v4 ``BVHLightSampler::PDF``).

        The product of the child probabilities on the leaf-to-root path of each light, times
        ``1 - p_inf``; ``p_inf / n_inf`` for an infinite light; 0 for a zero-power light or -1.

        Args:
            p: (N,3) shading points.
            n: (N,3) normals (zeros or ``None``: no normal).
            light: (N,) int64 light indices.

        Returns:
            (N,) float64 probabilities.
        """
        p, n = _as_points(p, n)
        light = light.to(p.device).reshape(-1)
        valid = (light >= 0) & (light < self.num_lights)
        li = torch.where(valid, light, 0)
        out = torch.zeros(light.shape, dtype=F64, device=p.device)
        p_inf = self.p_infinite
        if self.infinite_lights.numel():
            is_inf = torch.zeros(self.num_lights, dtype=torch.bool, device=p.device)
            is_inf[self.infinite_lights] = True
            out = torch.where(valid & is_inf[li], p_inf / self.infinite_lights.numel(), out)
        if self.num_nodes == 0:
            return out
        node = self.leaf_of_light[li]
        finite = valid & (node >= 0)
        prob = finite.to(F64)
        if self.num_nodes == 1:
            prob = torch.where(finite & self._root_alive(p, n), prob, 0.0)
        act = (finite & (node > 0)).nonzero().flatten()
        if act.numel():
            walk = native.leaf_pmf if native.usable(p) else LightBVH._walk_up
            prob[act] = prob[act] * walk(self, node[act], p[act], n[act])
        return torch.where(finite, prob * (1 - p_inf), out)

    def _walk_up(
        self, node: torch.Tensor, p: torch.Tensor, n: torch.Tensor, cut: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Product of the child probabilities from each leaf ``node`` (A,) up to the root (the tree part of the pmf).

        With ``cut`` (A, M), the walk of a lane stops at the first node found in its row of the cut, and a lane
        that reaches the root without meeting one gets 0 (:func:`.split.split_pmf`).
        """
        node = node.clone()
        prob = torch.ones(node.shape, dtype=F64, device=node.device)
        met = torch.zeros(node.shape, dtype=torch.bool, device=node.device)
        live = torch.arange(node.numel(), device=node.device)
        while live.numel() > 0:
            nd = node[live]
            par = self.parent[nd]
            step = par >= 0
            if cut is not None:
                in_cut = (cut[live] == nd[:, None]).any(1)
                met[live[in_cut]] = True
                step = step & ~in_cut
            live, nd, par = live[step], nd[step], par[step]
            if live.numel() == 0:
                break
            imp, c0 = self._child_importance(par, p[live], n[live])
            total = imp.sum(1)
            mine = imp.gather(1, (nd - c0)[:, None]).squeeze(1)
            prob[live] = prob[live] * torch.where(total > 0, mine / total.clamp(min=1e-300), 0.0)
            node[live] = par
        return prob if cut is None else torch.where(met, prob, 0.0)

    def node_probabilities(self, p: torch.Tensor, n: torch.Tensor | None) -> torch.Tensor:
        """(N,M) probability that a descent from the root (tree part only) passes through each node.

        Cost O(N M): for tests, exact variances and small batches.
        """
        p, n = _as_points(p, n)
        num, m = p.shape[0], self.num_nodes
        prob = torch.zeros(num, m, dtype=F64, device=p.device)
        if m == 0:
            return prob
        prob[:, 0] = self._root_alive(p, n).to(F64) if m == 1 else 1.0
        for a, b in zip(self.level_offsets[:-2], self.level_offsets[1:-1], strict=True):
            nodes = torch.arange(a, b, device=p.device)
            nodes = nodes[self.child[nodes] >= 0]
            if nodes.numel() == 0:
                continue
            c0 = self.child[nodes]
            feat = self.feat[torch.stack([c0, c0 + 1], 1)]  # (I,2,F)
            imp = _importance(feat[None], p[:, None, None, :], n[:, None, None, :])  # (N,I,2)
            total = imp.sum(2, keepdim=True)
            q = torch.where(total > 0, imp / total.clamp(min=1e-300), 0.0) * prob[:, nodes, None]
            prob[:, c0], prob[:, c0 + 1] = q[..., 0], q[..., 1]
        return prob

    def pmf_all(self, p: torch.Tensor, n: torch.Tensor | None) -> torch.Tensor:
        """(N,K) pmf of every light at every shading point (rows sum to 1 where any light has importance)."""
        p, n = _as_points(p, n)
        out = torch.zeros(p.shape[0], self.num_lights, dtype=F64, device=p.device)
        p_inf = self.p_infinite
        if self.infinite_lights.numel():
            out[:, self.infinite_lights] = p_inf / self.infinite_lights.numel()
        if self.num_nodes:
            prob = self.node_probabilities(p, n)
            leaves = (self.light >= 0).nonzero().flatten()
            out[:, self.light[leaves]] = prob[:, leaves] * (1 - p_inf)
        return out
