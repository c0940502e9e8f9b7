"""Piecewise-constant 1D and 2D distributions, sampled by inversion of float64 CDFs.

A function tabulated on ``n`` equal cells of ``[0, 1]`` (1D) or on an ``H x W`` grid over
``[0, 1]^2`` (2D: ``H`` rows along ``v``, ``W`` columns along ``u``) is sampled in proportion to
its values; the sample is continuous (uniform) within its cell, and the density is per unit
length or area of the unit interval or square. The 2D distribution draws a row from the marginal
(the rows' integrals), then a column from that row's conditional. Functions that are zero
everywhere fall back to the uniform density (pdf 1), as do rows of zeros as conditionals (such
rows are never chosen by the marginal). Sampling is vectorised: all conditional CDFs live in
one nondecreasing table (row ``r``'s CDF offset by ``r``), so a batch is one ``searchsorted``.

References:
    pbrt-v4 ``PiecewiseConstant1D`` and ``PiecewiseConstant2D`` (``src/pbrt/util/sampling.h``).
"""

from __future__ import annotations

import torch

__all__ = ["PiecewiseConstant1D", "PiecewiseConstant2D"]

# Largest uniform used: keeps ``u + row`` below ``row + 1`` in float64 for rows up to ~1e6.
_ONE_MINUS = 1.0 - 2.0**-32


def _check(func: torch.Tensor, ndim: int, what: str) -> torch.Tensor:
    if not isinstance(func, torch.Tensor) or func.ndim != ndim or 0 in func.shape:
        raise ValueError(f"{what} needs a non-empty {ndim}D tensor, got {getattr(func, 'shape', func)!r}")
    f = func.detach().double()
    if not bool(torch.isfinite(f).all()) or bool((f < 0).any()):
        raise ValueError(f"{what} values must be finite and >= 0")
    return f


def _row_cdfs(f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(R,n) values to ``(cdf (R,n+1) in [0,1], integral (R,))``; rows of zeros get the uniform CDF."""
    rows, n = f.shape
    integral = f.mean(1)
    cum = torch.cat([torch.zeros(rows, 1, dtype=f.dtype, device=f.device), torch.cumsum(f, 1) / n], 1)
    uniform = torch.linspace(0.0, 1.0, n + 1, dtype=f.dtype, device=f.device).expand(rows, n + 1)
    cdf = torch.where((integral > 0)[:, None], cum / integral.clamp(min=1e-300)[:, None], uniform)
    cdf[:, -1] = 1.0
    return cdf, integral


def _invert_rows(cdf: torch.Tensor, flat: torch.Tensor, row: torch.Tensor, u: torch.Tensor):
    """Invert row ``row`` of ``cdf`` (R,n+1) at ``u``: ``(cell index, fraction in [0,1))``.

    ``flat`` is ``(cdf + arange(R)[:, None]).reshape(-1)``, nondecreasing; the cell is the last
    one whose CDF is ``<= u`` (so cells of zero probability are skipped).
    """
    n = cdf.shape[1] - 1
    u = u.double().clamp(0.0, _ONE_MINUS)
    pos = torch.searchsorted(flat, (u + row)[:, None].contiguous(), right=True).squeeze(1) - 1
    idx = (pos - row * (n + 1)).clamp(0, n - 1)
    lo = cdf[row, idx]
    width = cdf[row, idx + 1] - lo
    frac = torch.where(width > 0, (u - lo) / width.clamp(min=1e-300), torch.zeros_like(u)).clamp(0.0, _ONE_MINUS)
    return idx, frac


class PiecewiseConstant1D:
    """A piecewise-constant density on ``[0, 1]`` proportional to ``func`` (n,) (uniform if all zero).

    Attributes:
        func: (n,) float64 values.
        cdf: (n+1,) float64 CDF at the cell edges.
        integral: the integral of ``func`` over ``[0, 1]`` (its mean).

    Example:
        >>> d = PiecewiseConstant1D(torch.tensor([1.0, 3.0]))
        >>> x, pdf, i = d.sample(torch.tensor([0.25, 0.625]))
        >>> x.tolist(), pdf.tolist(), i.tolist()
        ([0.5, 0.75], [1.5, 1.5], [1, 1])
    """

    def __init__(self, func: torch.Tensor) -> None:
        f = _check(func, 1, "PiecewiseConstant1D")
        self.func = f
        cdf, integral = _row_cdfs(f[None])
        self.cdf = cdf[0]
        self.integral = float(integral[0])
        self._flat = self.cdf.contiguous()

    @property
    def size(self) -> int:
        """Number of cells."""
        return self.func.numel()

    def _density(self, idx: torch.Tensor) -> torch.Tensor:
        if self.integral <= 0:
            return torch.ones(idx.shape, dtype=torch.float64, device=idx.device)
        return self.func[idx] / self.integral

    def sample(self, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(N,) uniforms to ``(x (N,) in [0,1], pdf (N,), cell index (N,) int64)``, in ``u``'s dtype."""
        zero = torch.zeros(u.shape, dtype=torch.int64, device=u.device)
        idx, frac = _invert_rows(self.cdf[None], self._flat, zero, u)
        x = ((idx + frac) / self.size).clamp(0.0, 1.0)
        return x.to(u.dtype), self._density(idx).to(u.dtype), idx

    def pdf(self, x: torch.Tensor) -> torch.Tensor:
        """Density (N,) at points ``x`` (N,) of ``[0, 1]`` (the cell containing each point)."""
        idx = (x.double() * self.size).long().clamp(0, self.size - 1)
        return self._density(idx).to(x.dtype)


class PiecewiseConstant2D:
    """A piecewise-constant density on ``[0, 1]^2`` proportional to ``func`` (H,W) (uniform if all zero).

    Row ``j`` covers ``v`` in ``[j/H, (j+1)/H)`` and column ``i`` covers ``u`` in ``[i/W, (i+1)/W)``.

    Attributes:
        func: (H,W) float64 values.
        conditional_cdf: (H,W+1) float64 CDFs of the columns within each row.
        marginal: :class:`PiecewiseConstant1D` over the rows' integrals.
        integral: the integral of ``func`` over ``[0, 1]^2`` (its mean).

    Example:
        >>> d = PiecewiseConstant2D(torch.tensor([[0.0, 0.0], [1.0, 3.0]]))
        >>> uv, pdf = d.sample(torch.tensor([[0.625, 0.5]]))
        >>> uv.tolist(), pdf.tolist(), d.pdf(torch.tensor([[0.2, 0.2]])).tolist()
        ([[0.75, 0.75]], [3.0], [0.0])
    """

    def __init__(self, func: torch.Tensor) -> None:
        f = _check(func, 2, "PiecewiseConstant2D")
        self.func = f
        self.conditional_cdf, row_integrals = _row_cdfs(f)
        self.marginal = PiecewiseConstant1D(row_integrals)
        self.integral = self.marginal.integral
        rows = torch.arange(f.shape[0], dtype=torch.float64, device=f.device)
        self._flat = (self.conditional_cdf + rows[:, None]).reshape(-1).contiguous()

    @property
    def offset_cdf(self) -> torch.Tensor:
        """(H (W+1),) float64: row ``r``'s conditional CDF plus ``r``, flattened (what sampling searches)."""
        return self._flat

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)``: rows (along ``v``) and columns (along ``u``)."""
        return (self.func.shape[0], self.func.shape[1])

    def cell_pdf(self, row: torch.Tensor, col: torch.Tensor) -> torch.Tensor:
        """Float64 density per unit area on cells ``(row, col)`` (int64 tensors)."""
        if self.integral <= 0:
            return torch.ones(row.shape, dtype=torch.float64, device=row.device)
        return self.func[row, col] / self.integral

    def sample_cells(
        self, u: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(N,2) uniforms to ``(row, col, fraction_v, fraction_u, pdf)``.

        The cell (int64), float64 positions within it in ``[0, 1)``, and the float64 density per
        unit area of ``[0, 1]^2``.
        """
        zero = torch.zeros(u.shape[0], dtype=torch.int64, device=u.device)
        row, fv = _invert_rows(self.marginal.cdf[None], self.marginal._flat, zero, u[:, 1])
        col, fu = _invert_rows(self.conditional_cdf, self._flat, row, u[:, 0])
        return row, col, fv, fu, self.cell_pdf(row, col)

    def sample(self, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N,2) uniforms ``(u_0 for the column, u_1 for the row)`` to ``(uv (N,2), pdf (N,))``, in ``u``'s dtype."""
        h, w = self.shape
        row, col, fv, fu, pdf = self.sample_cells(u)
        uv = torch.stack([(col + fu) / w, (row + fv) / h], 1).clamp(0.0, 1.0)
        return uv.to(u.dtype), pdf.to(u.dtype)

    def pdf(self, uv: torch.Tensor) -> torch.Tensor:
        """Density (N,) per unit area at points ``uv`` (N,2) of ``[0, 1]^2``."""
        h, w = self.shape
        col = (uv[:, 0].double() * w).long().clamp(0, w - 1)
        row = (uv[:, 1].double() * h).long().clamp(0, h - 1)
        return self.cell_pdf(row, col).to(uv.dtype)
