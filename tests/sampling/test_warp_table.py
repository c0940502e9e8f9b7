"""Every warp in one table: chi-square against its pdf, inverse round trip, batch invariance."""

from __future__ import annotations

import math

import pytest
import torch

import torchrt.sampling.warps as W
from torchrt.testing.chi2 import ChiSquareTest, PlanarDomain, SphericalDomain

SPHERE, PLANE, UNIT = SphericalDomain(), PlanarDomain(), PlanarDomain(((0.0, 1.0), (0.0, 1.0)))
# A cone of about 35 degrees whose rim lies on a cell edge of the 101 x 101 (phi, cos theta) grid:
# a pdf discontinuity inside a cell is integrated badly by the sub-grid rule.
COS_CONE = -1 + 2 * 92 / 101

# (name, forward, pdf(points), inverse or None, domain)
TABLE = [
    ("uniform_sphere", W.square_to_uniform_sphere, W.square_to_uniform_sphere_pdf, W.uniform_sphere_to_square,
     SPHERE),
    ("uniform_hemisphere", W.square_to_uniform_hemisphere,
     lambda v: W.square_to_uniform_hemisphere_pdf(v, check_domain=True), W.uniform_hemisphere_to_square,
     SPHERE),
    ("cosine_hemisphere", W.square_to_cosine_hemisphere,
     lambda v: W.square_to_cosine_hemisphere_pdf(v, check_domain=True), W.cosine_hemisphere_to_square,
     SPHERE),
    ("uniform_cone", lambda u: W.square_to_uniform_cone(u, COS_CONE),
     lambda v: W.square_to_uniform_cone_pdf(v, COS_CONE, check_domain=True),
     lambda v: W.uniform_cone_to_square(v, COS_CONE), SPHERE),
    ("disk_concentric", W.square_to_uniform_disk_concentric,
     lambda p: W.square_to_uniform_disk_concentric_pdf(p, check_domain=True), W.uniform_disk_concentric_to_square,
     PLANE),
    ("uniform_triangle", W.square_to_uniform_triangle,
     lambda b: W.square_to_uniform_triangle_pdf(b, check_domain=True), W.uniform_triangle_to_square, UNIT),
]  # fmt: skip
IDS = [row[0] for row in TABLE]


@pytest.mark.parametrize(("name", "forward", "pdf", "inverse", "domain"), TABLE, ids=IDS)
def test_chi2(name, forward, pdf, inverse, domain):
    # The cone needs more samples per populated cell: it covers 8.5% of the (phi, cos) rectangle.
    count = 2_000_000 if name == "uniform_cone" else 500_000
    # Planar supports have curved or diagonal edges through cells: integrate those cells finely.
    res, ires = (101, 4) if domain is SPHERE else (51, 32)
    test = ChiSquareTest(domain, forward, pdf, sample_count=count, res=res, ires=ires, seed=11)
    assert test.run(significance=0.01, test_count=len(TABLE)), "\n".join(test.messages)
    # The tabulated pdf integrates to 1 over the domain.
    assert float(test.expected.sum()) / count == pytest.approx(1.0, abs=2e-3)


@pytest.mark.parametrize(("name", "forward", "pdf", "inverse", "domain"), TABLE, ids=IDS)
def test_inverse_and_batch_invariance(name, forward, pdf, inverse, domain):
    g = torch.linspace(1e-6, 1 - 1e-6, 10, dtype=torch.float64)
    grid = torch.stack(torch.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    out = forward(grid)
    torch.testing.assert_close(forward(inverse(out)), out, atol=1e-6, rtol=0)
    # One row alone equals that row inside the batch.
    for i in (0, 37, 99):
        torch.testing.assert_close(forward(grid[i : i + 1]), out[i : i + 1], atol=0, rtol=0)
    assert bool(torch.isfinite(out).all())


def test_chi2_rejects_a_wrong_pdf():
    # Control: cosine samples tested against the uniform-hemisphere pdf must fail, with a message.
    wrong = lambda v: W.square_to_uniform_hemisphere_pdf(v, check_domain=True)  # noqa: E731
    test = ChiSquareTest(SPHERE, W.square_to_cosine_hemisphere, wrong, sample_count=200_000)
    assert not test.run()
    assert any("rejected" in m for m in test.messages)
    # Samples where the pdf is zero are caught too.
    test = ChiSquareTest(SPHERE, W.square_to_uniform_sphere, wrong, sample_count=50_000)
    assert not test.run()
    assert any("pdf is 0" in m or "integrates" in m for m in test.messages)


def test_sphere_cone_matches_subtended_solid_angle():
    # The cone of a sphere of radius r seen from distance d has cos_max = sqrt(1 - (r/d)^2);
    # its solid angle 2 pi (1 - cos_max) is the reciprocal of the cone pdf.
    r, d = 0.5, 2.0
    cos_max = math.sqrt(1 - (r / d) ** 2)
    pdf = float(W.square_to_uniform_cone_pdf(torch.tensor([[0.0, 0.0, 1.0]]), cos_max)[0])
    assert pdf == pytest.approx(1 / (2 * math.pi * (1 - cos_max)))
