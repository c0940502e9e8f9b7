"""Chi-square goodness-of-fit test of a sampling routine against its pdf (after Mitsuba 3's ``mitsuba.chi2``).

A *domain* maps samples to a 2D parameter rectangle (and back); the harness histograms
``sample_count`` samples over a ``res x res`` grid, integrates the pdf over every cell on an
``ires x ires`` sub-grid (midpoint rule), pools cells whose expected count is below 5, and
compares the two with Pearson's statistic. The p-value is Sidak-corrected for ``test_count``
tests. Uniform inputs come from the counter-based hash (never the global RNG), so a test is
deterministic for a given seed. On failure, ``messages`` explains why and ``histogram`` /
``expected`` hold both tables for plotting.

References:
    W. Jakob et al., Mitsuba 3, ``src/python/python/chi2.py``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import torch

from torchrt.sampling.hashing import hash_uniform

__all__ = ["ChiSquareTest", "PlanarDomain", "SphericalDomain"]


@dataclass(frozen=True)
class SphericalDomain:
    """Unit directions, parameterised by ``(phi, cos theta)`` in ``[-pi, pi] x [-1, 1]``.

    The map preserves area: a cell of size ``dphi x dcos`` covers ``dphi dcos`` steradians, so a
    pdf per unit solid angle integrates over cells with no Jacobian.
    """

    bounds: tuple[tuple[float, float], tuple[float, float]] = ((-math.pi, math.pi), (-1.0, 1.0))

    def to_2d(self, v: torch.Tensor) -> torch.Tensor:
        """(N,3) directions to (N,2) ``(phi, cos theta)``."""
        return torch.stack([torch.atan2(v[:, 1], v[:, 0]), v[:, 2].clamp(-1, 1)], 1)

    def from_2d(self, p: torch.Tensor) -> torch.Tensor:
        """(N,2) ``(phi, cos theta)`` to (N,3) directions."""
        sin_t = torch.sqrt((1 - p[:, 1] ** 2).clamp(min=0))
        return torch.stack([sin_t * torch.cos(p[:, 0]), sin_t * torch.sin(p[:, 0]), p[:, 1]], 1)

    def jacobian(self, p: torch.Tensor) -> torch.Tensor:
        """Measure of the target per unit parameter area (1: area preserving)."""
        return torch.ones(p.shape[0], dtype=p.dtype)

    def in_domain(self, v: torch.Tensor) -> torch.Tensor:
        """Whether samples are unit directions."""
        return (v.norm(dim=1) - 1).abs() < 1e-3


@dataclass(frozen=True)
class PlanarDomain:
    """Points of a rectangle ``bounds = ((x0, x1), (y0, y1))`` (default ``[-1, 1]^2``), pdf per unit area."""

    bounds: tuple[tuple[float, float], tuple[float, float]] = ((-1.0, 1.0), (-1.0, 1.0))

    def to_2d(self, v: torch.Tensor) -> torch.Tensor:
        """Identity on (N,2) points."""
        return v

    def from_2d(self, p: torch.Tensor) -> torch.Tensor:
        """Identity on (N,2) points."""
        return p

    def jacobian(self, p: torch.Tensor) -> torch.Tensor:
        """1: the parameters are the points."""
        return torch.ones(p.shape[0], dtype=p.dtype)

    def in_domain(self, v: torch.Tensor) -> torch.Tensor:
        """Whether points lie inside ``bounds``."""
        (x0, x1), (y0, y1) = self.bounds
        return (v[:, 0] >= x0) & (v[:, 0] <= x1) & (v[:, 1] >= y0) & (v[:, 1] <= y1)


@dataclass
class ChiSquareTest:
    """Pearson chi-square test of ``sample_func`` against ``pdf_func`` over ``domain``.

    Args:
        domain: a :class:`SphericalDomain`, :class:`PlanarDomain` or an object with the same methods.
        sample_func: maps (N, sample_dim) uniforms in ``[0,1)`` to samples (N,d); it may return
            ``(samples, weight)``, in which case lanes with weight 0 count as failed samples.
        pdf_func: maps (M,d) domain points to (M,) densities in the domain's measure (0 off the support).
        sample_dim: uniforms per sample.
        sample_count: number of samples.
        res: histogram cells per side (odd, so that cell edges avoid symmetry planes).
        ires: pdf evaluations per cell side.
        seed: seed of the hashed uniforms.

    Example:
        >>> from torchrt.sampling.warps import square_to_cosine_hemisphere, square_to_cosine_hemisphere_pdf
        >>> t = ChiSquareTest(SphericalDomain(), square_to_cosine_hemisphere,
        ...                   lambda v: square_to_cosine_hemisphere_pdf(v, check_domain=True), sample_count=100_000)
        >>> t.run()
        True
    """

    domain: object
    sample_func: Callable[[torch.Tensor], torch.Tensor | tuple[torch.Tensor, torch.Tensor]]
    pdf_func: Callable[[torch.Tensor], torch.Tensor]
    sample_dim: int = 2
    sample_count: int = 1_000_000
    res: int = 101
    ires: int = 4
    seed: int = 0
    messages: list[str] = field(default_factory=list)
    histogram: torch.Tensor | None = None
    expected: torch.Tensor | None = None
    p_value: float | None = None

    def _cell_edges(self) -> tuple[torch.Tensor, torch.Tensor]:
        (x0, x1), (y0, y1) = self.domain.bounds  # type: ignore[attr-defined]
        return (torch.linspace(x0, x1, self.res + 1, dtype=torch.float64),
                torch.linspace(y0, y1, self.res + 1, dtype=torch.float64))  # fmt: skip

    def tabulate_histogram(self) -> torch.Tensor:
        """Histogram of the samples (res, res), float64; records out-of-domain samples in ``messages``."""
        idx = torch.arange(self.sample_count, dtype=torch.int64)
        u = torch.stack([hash_uniform(idx, 0, d, self.seed) for d in range(self.sample_dim)], 1).double()
        out = self.sample_func(u)
        samples, weight = out if isinstance(out, tuple) else (out, None)
        samples = samples.double()
        keep = torch.isfinite(samples).all(1)
        if weight is not None:
            if bool((weight < 0).any()):
                self.messages.append("sample_func returned negative weights")
            keep = keep & (weight > 0)
        inside = self.domain.in_domain(samples)  # type: ignore[attr-defined]
        if bool((keep & ~inside).any()):
            self.messages.append(f"{int((keep & ~inside).sum())} samples fall outside the domain")
        p = self.domain.to_2d(samples[keep & inside])  # type: ignore[attr-defined]
        (x0, x1), (y0, y1) = self.domain.bounds  # type: ignore[attr-defined]
        ix = ((p[:, 0] - x0) / (x1 - x0) * self.res).long().clamp(0, self.res - 1)
        iy = ((p[:, 1] - y0) / (y1 - y0) * self.res).long().clamp(0, self.res - 1)
        hist = torch.zeros(self.res * self.res, dtype=torch.float64).index_add_(
            0, iy * self.res + ix, torch.ones(len(ix), dtype=torch.float64)
        )
        self.histogram = hist.reshape(self.res, self.res)
        return self.histogram

    def tabulate_pdf(self) -> torch.Tensor:
        """Expected counts per cell (res, res): the pdf integrated over each cell times ``sample_count``."""
        (x0, x1), (y0, y1) = self.domain.bounds  # type: ignore[attr-defined]
        n = self.res * self.ires
        xs = x0 + (torch.arange(n, dtype=torch.float64) + 0.5) * (x1 - x0) / n
        ys = y0 + (torch.arange(n, dtype=torch.float64) + 0.5) * (y1 - y0) / n
        gy, gx = torch.meshgrid(ys, xs, indexing="ij")
        p = torch.stack([gx.reshape(-1), gy.reshape(-1)], 1)
        pts = self.domain.from_2d(p)  # type: ignore[attr-defined]
        pdf = self.pdf_func(pts).double() * self.domain.jacobian(p)  # type: ignore[attr-defined]
        if bool((pdf < 0).any()):
            self.messages.append("pdf_func returned negative values")
        cell = (x1 - x0) * (y1 - y0) / (n * n)
        dens = (pdf * cell).reshape(self.res, self.ires, self.res, self.ires).sum((1, 3))
        total = float(dens.sum())
        if total > 1.01:
            self.messages.append(f"the pdf integrates to {total:.4f} > 1 over the domain")
        self.expected = dens * self.sample_count
        return self.expected

    def run(self, significance: float = 0.01, test_count: int = 1) -> bool:
        """Run the test; True when it passes at ``significance`` after Sidak correction over ``test_count``."""
        hist = self.tabulate_histogram() if self.histogram is None else self.histogram
        exp = self.tabulate_pdf() if self.expected is None else self.expected
        if self.messages:
            return False
        h, e = hist.reshape(-1), exp.reshape(-1)
        if bool(((e == 0) & (h > 0)).any()):
            self.messages.append(f"{int(((e == 0) & (h > 0)).sum())} samples land in cells where the pdf is 0")
            return False
        order = torch.argsort(e)
        h, e = h[order], e[order]
        # Pool the cells with too few expected samples into one.
        small = e < 5
        pooled_e, pooled_h = float(e[small].sum()), float(h[small].sum())
        e, h = e[~small], h[~small]
        stat = float(((h - e) ** 2 / e).sum())
        dof = e.numel() - 1
        if pooled_e >= 5:
            stat += (pooled_h - pooled_e) ** 2 / pooled_e
            dof += 1
        if dof < 1:
            self.messages.append("too few populated cells for a test; increase sample_count")
            return False
        p = float(
            torch.special.gammaincc(
                torch.tensor(dof / 2.0, dtype=torch.float64), torch.tensor(stat / 2.0, dtype=torch.float64)
            )
        )
        self.p_value = p
        alpha = 1.0 - (1.0 - significance) ** (1.0 / test_count)
        if p < alpha or not math.isfinite(p):
            self.messages.append(f"rejected: chi2 = {stat:.1f}, dof = {dof}, p = {p:.3g} < {alpha:.3g}")
            return False
        return True
