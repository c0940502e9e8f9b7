"""Discrete sampling: one choice among weights with the uniform remapped for reuse, and alias tables.

References:
    pbrt-v4 ``SampleDiscrete`` and ``AliasTable`` (``src/pbrt/util/sampling.h``);
    A. J. Walker, "An efficient method for generating discrete random variables with general
    distributions", ACM TOMS 1977; M. D. Vose, IEEE TSE 1991 (the O(n) construction).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = ["AliasTable", "sample_discrete"]


def sample_discrete(weights: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Choose index ``i`` with probability ``w_i / sum(w)`` per lane, by inversion of the CDF.

    Args:
        weights: (N,K) non-negative weights per lane (rows of zeros give an invalid choice).
        u: (N,) uniforms in ``[0, 1)``.

    Returns:
        ``(index, pmf, u_remapped)``: (N,) int64 choice (-1 where the row sums to 0), its
        probability, and ``u`` rescaled to ``[0, 1)`` within the chosen interval, so that one
        uniform can drive a whole tree descent (pbrt's ``SampleDiscrete``).

    Example:
        >>> i, p, _ = sample_discrete(torch.tensor([[1.0, 3.0]]), torch.tensor([0.5]))
        >>> int(i[0]), float(p[0])
        (1, 0.75)
    """
    total = weights.sum(1)
    cdf = torch.cumsum(weights, 1)
    target = u * total
    idx = torch.searchsorted(cdf, target[:, None], right=True).squeeze(1).clamp(max=weights.shape[1] - 1)
    # Never pick a zero-weight entry (ties at the CDF's flat parts move to the next positive one).
    w = weights.gather(1, idx[:, None]).squeeze(1)
    lower = torch.where(idx > 0, cdf.gather(1, (idx - 1).clamp(min=0)[:, None]).squeeze(1), torch.zeros_like(total))
    valid = (total > 0) & (w > 0)
    pmf = torch.where(valid, w / total.clamp(min=1e-300), torch.zeros_like(w))
    remapped = ((target - lower) / w.clamp(min=1e-300)).clamp(0.0, 1.0 - 2.0**-24)
    return torch.where(valid, idx, -1), pmf, torch.where(valid, remapped, torch.zeros_like(remapped))


@dataclass(frozen=True)
class AliasTable:
    """Walker's alias table over fixed weights: O(1) sampling per lane.

    Attributes:
        prob: (K,) probability of keeping bin ``i`` (else its alias).
        alias: (K,) int64 alias of each bin.
        pmf_table: (K,) normalised probabilities.
    """

    prob: torch.Tensor
    alias: torch.Tensor
    pmf_table: torch.Tensor

    @staticmethod
    def build(weights: torch.Tensor) -> AliasTable:
        """Vose's O(K) construction (a loop over bins, done once on the CPU).

        Raises:
            ValueError: negative, non-finite or all-zero weights.
        """
        w = weights.detach().double().cpu()
        if w.ndim != 1 or w.numel() == 0 or not bool(torch.isfinite(w).all()) or bool((w < 0).any()):
            raise ValueError("AliasTable weights must be a non-empty 1D tensor of finite values >= 0")
        if float(w.sum()) <= 0:
            raise ValueError("AliasTable weights sum to 0")
        k = w.numel()
        pmf = w / w.sum()
        scaled = (pmf * k).tolist()
        prob, alias = [1.0] * k, list(range(k))
        small = [i for i, p in enumerate(scaled) if p < 1.0]
        large = [i for i, p in enumerate(scaled) if p >= 1.0]
        while small and large:
            s, g = small.pop(), large.pop()
            prob[s], alias[s] = scaled[s], g
            scaled[g] -= 1.0 - scaled[s]
            (small if scaled[g] < 1.0 else large).append(g)
        for i in small + large:
            prob[i] = 1.0
        device = weights.device
        return AliasTable(torch.tensor(prob, dtype=torch.float64, device=device),
                          torch.tensor(alias, dtype=torch.int64, device=device), pmf.to(device))  # fmt: skip

    def sample(self, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N,) uniforms to ``(index, pmf)``."""
        k = self.prob.numel()
        scaled = u.double() * k
        i = scaled.long().clamp(max=k - 1)
        keep = (scaled - i) < self.prob[i]
        idx = torch.where(keep, i, self.alias[i])
        return idx, self.pmf_table[idx]

    def pmf(self, index: torch.Tensor) -> torch.Tensor:
        """Probability of each index."""
        return self.pmf_table[index]
