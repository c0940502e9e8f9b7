from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import stats

from torchrt.sampling.warps import (
    square_to_uniform_disk_concentric,
    square_to_uniform_disk_concentric_pdf,
    uniform_disk_concentric_to_square,
)

F64 = torch.float64
P_MIN = 1e-3


def grid(n: int, lo: float, hi: float, dtype: torch.dtype = F64) -> torch.Tensor:
    t = torch.linspace(lo, hi, n, dtype=dtype)
    return torch.stack(torch.meshgrid(t, t, indexing="ij"), -1).reshape(-1, 2)


@pytest.mark.parametrize(
    ("u", "p"),
    [
        ((0.5, 0.5), (0.0, 0.0)),
        ((1.0, 0.5), (1.0, 0.0)),
        ((0.5, 1.0), (0.0, 1.0)),
        ((0.0, 0.5), (-1.0, 0.0)),
        ((0.5, 0.0), (0.0, -1.0)),
        ((1.0, 1.0), (math.sqrt(0.5), math.sqrt(0.5))),
        ((0.0, 0.0), (-math.sqrt(0.5), -math.sqrt(0.5))),
        ((0.75, 0.5), (0.5, 0.0)),
    ],
)
@pytest.mark.parametrize("dtype", [torch.float32, F64])
def test_point_values(u: tuple[float, float], p: tuple[float, float], dtype: torch.dtype) -> None:
    out = square_to_uniform_disk_concentric(torch.tensor([u], dtype=dtype))
    assert out.dtype == dtype and out.shape == (1, 2)
    torch.testing.assert_close(out, torch.tensor([p], dtype=dtype), atol=1e-6, rtol=0)


def test_centre_is_finite_with_gradient() -> None:
    u = torch.tensor([[0.5, 0.5], [0.5, 0.7], [0.2, 0.5]], dtype=F64, requires_grad=True)
    out = square_to_uniform_disk_concentric(u)
    out.sum().backward()
    assert u.grad is not None
    assert bool(torch.isfinite(out).all()) and bool(torch.isfinite(u.grad).all())


def test_outputs_inside_unit_disk() -> None:
    u = torch.cat([grid(101, 0.0, 1.0), torch.rand(10_000, 2, generator=torch.Generator().manual_seed(0), dtype=F64)])
    p = square_to_uniform_disk_concentric(u)
    r = p.norm(dim=1)
    assert bool((r <= 1.0 + 1e-12).all())
    # the square's boundary maps onto the circle
    edge = torch.cat([u[:, :1].clamp(0, 1), torch.zeros_like(u[:, :1])], -1)
    torch.testing.assert_close(square_to_uniform_disk_concentric(edge).norm(dim=1), torch.ones(len(u), dtype=F64))


def test_radius_is_chebyshev_distance() -> None:
    # concentric squares map to concentric circles: r = max(|2u-1|, |2v-1|)
    u = grid(23, 0.0, 1.0)
    r = square_to_uniform_disk_concentric(u).norm(dim=1)
    torch.testing.assert_close(r, (2 * u - 1).abs().amax(dim=1))


def test_inverse_round_trip_square() -> None:
    u = grid(10, 1e-6, 1 - 1e-6)
    back = uniform_disk_concentric_to_square(square_to_uniform_disk_concentric(u))
    torch.testing.assert_close(back, u, atol=1e-5, rtol=0)


def test_inverse_round_trip_square_random_all_sectors() -> None:
    u = torch.rand(20_000, 2, generator=torch.Generator().manual_seed(1), dtype=F64)
    a = 2 * u - 1
    ax, ay = a.unbind(-1)
    # every sector (right, left, top, bottom), on both sides of its axis, is exercised
    for sector, across in ((ax > ay.abs(), ay), (-ax > ay.abs(), ay), (ay > ax.abs(), ax), (-ay > ax.abs(), ax)):
        assert int((sector & (across > 0)).sum()) > 1000
        assert int((sector & (across < 0)).sum()) > 1000
    back = uniform_disk_concentric_to_square(square_to_uniform_disk_concentric(u))
    torch.testing.assert_close(back, u, atol=1e-9, rtol=0)


def test_inverse_round_trip_disk() -> None:
    g = torch.Generator().manual_seed(2)
    r = torch.rand(20_000, generator=g, dtype=F64).sqrt()
    phi = torch.rand(20_000, generator=g, dtype=F64) * 2 * math.pi - math.pi
    p = torch.stack([r * phi.cos(), r * phi.sin()], -1)
    u = uniform_disk_concentric_to_square(p)
    assert bool(((u >= 0) & (u <= 1)).all())
    torch.testing.assert_close(square_to_uniform_disk_concentric(u), p, atol=1e-9, rtol=0)


def test_inverse_point_values() -> None:
    s = math.sqrt(0.125)  # (s, -s) has radius 1/2 on the lower-right diagonal
    p = torch.tensor([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [s, -s]], dtype=F64)
    expected = torch.tensor([[0.5, 0.5], [1.0, 0.5], [0.5, 1.0], [0.0, 0.5], [0.5, 0.0], [0.75, 0.25]], dtype=F64)
    torch.testing.assert_close(uniform_disk_concentric_to_square(p), expected, atol=1e-12, rtol=0)


def test_jacobian_matches_pdf() -> None:
    # density on the disk = 1 / |det J|; with the pdf of 1/pi that is |det J| = pi everywhere
    u = torch.rand(200, 2, generator=torch.Generator().manual_seed(3), dtype=F64) * 0.98 + 0.01
    a = 2 * u - 1
    u = u[((a[:, 0].abs() - a[:, 1].abs()).abs() > 0.01)]  # keep off the diagonal seams
    for ui in u:
        jac = torch.autograd.functional.jacobian(lambda x: square_to_uniform_disk_concentric(x[None])[0], ui)
        pdf = square_to_uniform_disk_concentric_pdf(square_to_uniform_disk_concentric(ui[None]))
        assert float(torch.linalg.det(jac).abs()) == pytest.approx(1.0 / float(pdf[0]), rel=1e-9)


def chi2_rings_sectors(p: np.ndarray, rings: int, sectors: int, phase: float) -> float:
    r2 = (p**2).sum(1)
    ring = np.minimum((r2 * rings).astype(np.int64), rings - 1)  # equal area: r^2 in [k/K, (k+1)/K)
    phi = np.mod(np.arctan2(p[:, 1], p[:, 0]) - phase, 2 * np.pi)
    sector = np.minimum((phi / (2 * np.pi) * sectors).astype(np.int64), sectors - 1)
    counts = np.bincount(ring * sectors + sector, minlength=rings * sectors)
    assert counts.sum() == len(p)
    return float(stats.chisquare(counts).pvalue)


@pytest.mark.parametrize(("rings", "sectors", "phase"), [(10, 1, 0.0), (1, 16, 0.0), (8, 12, 0.3), (5, 7, 1.0)])
def test_area_uniformity(rings: int, sectors: int, phase: float) -> None:
    u = torch.rand(100_000, 2, generator=torch.Generator().manual_seed(4), dtype=F64)
    p = square_to_uniform_disk_concentric(u).numpy()
    assert chi2_rings_sectors(p, rings, sectors, phase) > P_MIN


def test_area_uniformity_detects_bad_warp() -> None:
    # guards the test above: the naive polar map (r = u) crowds the centre and must fail
    u = torch.rand(100_000, 2, generator=torch.Generator().manual_seed(4), dtype=F64)
    phi = 2 * math.pi * u[:, 1]
    p = torch.stack([u[:, 0] * phi.cos(), u[:, 0] * phi.sin()], -1).numpy()
    assert chi2_rings_sectors(p, 10, 1, 0.0) < P_MIN


def test_pdf_inside_and_outside() -> None:
    inside = torch.tensor([[0.0, 0.0], [0.5, -0.5], [1.0, 0.0], [0.0, -1.0], [-0.7, 0.7]], dtype=F64)
    outside = torch.tensor([[1.0, 1e-3], [2.0, 0.0], [-0.8, -0.8], [0.0, -1.0001]], dtype=F64)
    torch.testing.assert_close(
        square_to_uniform_disk_concentric_pdf(inside, check_domain=True), torch.full((5,), 1 / math.pi, dtype=F64)
    )
    torch.testing.assert_close(
        square_to_uniform_disk_concentric_pdf(outside, check_domain=True), torch.zeros(4, dtype=F64)
    )
    # without the domain check the density is constant
    torch.testing.assert_close(square_to_uniform_disk_concentric_pdf(outside), torch.full((4,), 1 / math.pi, dtype=F64))


def test_pdf_shape_and_dtype() -> None:
    p = torch.zeros(3, 4, 2, dtype=torch.float32)
    pdf = square_to_uniform_disk_concentric_pdf(p, check_domain=True)
    assert pdf.shape == (3, 4) and pdf.dtype == torch.float32


def test_pdf_integrates_to_one() -> None:
    # midpoint rule over [-1,1]^2 with the domain check
    n = 1000
    pts = grid(n, -1 + 1 / n, 1 - 1 / n)
    total = float(square_to_uniform_disk_concentric_pdf(pts, check_domain=True).sum()) * (2 / n) ** 2
    assert total == pytest.approx(1.0, abs=2e-3)
