from __future__ import annotations

import math

import pytest
import torch
from scipy import stats

from torchrt.geometry.frame import local_to_world, orthonormal_basis
from torchrt.sampling.warps import (
    cosine_hemisphere_to_square,
    square_to_cosine_hemisphere,
    square_to_cosine_hemisphere_pdf,
    square_to_uniform_hemisphere,
    square_to_uniform_hemisphere_pdf,
    uniform_hemisphere_to_square,
)

WARPS = [
    (square_to_uniform_hemisphere, square_to_uniform_hemisphere_pdf, uniform_hemisphere_to_square,
     lambda a, b: b - a),
    (square_to_cosine_hemisphere, square_to_cosine_hemisphere_pdf, cosine_hemisphere_to_square,
     lambda a, b: b * b - a * a),
]  # fmt: skip


@pytest.mark.parametrize(("warp", "pdf", "inverse", "cdf_mass"), WARPS)
def test_hemisphere_warp(warp, pdf, inverse, cdf_mass):
    g = torch.Generator().manual_seed(3)
    u = torch.rand(200_000, 2, generator=g, dtype=torch.float64)
    v = warp(u)
    torch.testing.assert_close(v.norm(dim=1), torch.ones(len(v), dtype=torch.float64))
    assert bool((v[:, 2] >= 0).all())
    # Chi-square of cos(theta) in 20 bins against the pdf's mass (uniform: dz; cosine: d(z^2)).
    edges = torch.linspace(0, 1, 21, dtype=torch.float64)
    counts = torch.histc(v[:, 2], bins=20, min=0, max=1)
    expected = torch.tensor([cdf_mass(float(edges[i]), float(edges[i + 1])) for i in range(20)]) * len(v)
    assert stats.chisquare(counts.numpy(), expected.numpy()).pvalue > 0.01
    # The pdf integrates to 1 over the hemisphere (uniform directions on the sphere, 4 pi each).
    w = torch.nn.functional.normalize(torch.randn(400_000, 3, generator=g, dtype=torch.float64), dim=1)
    integral = float((pdf(w, check_domain=True) * 4 * math.pi).mean())
    assert integral == pytest.approx(1.0, abs=0.01)
    assert float(pdf(torch.tensor([[0.0, 0.0, -1.0]], dtype=torch.float64), check_domain=True)[0]) == 0.0
    # Inverse round trip on an interior grid.
    grid = torch.stack(
        torch.meshgrid(torch.linspace(0.01, 0.99, 10), torch.linspace(0.01, 0.99, 10), indexing="ij"), -1
    )
    grid = grid.reshape(-1, 2).double()
    torch.testing.assert_close(warp(inverse(warp(grid))), warp(grid), atol=1e-7, rtol=0)


def test_frame_orthonormal():
    g = torch.Generator().manual_seed(4)
    n = torch.nn.functional.normalize(torch.randn(1000, 3, generator=g), dim=1)
    n[0] = torch.tensor([0.0, 0.0, -1.0])
    s, t = orthonormal_basis(n)
    for a, b in ((s, t), (s, n), (t, n)):
        assert float((a * b).sum(1).abs().max()) < 1e-5
    torch.testing.assert_close(torch.linalg.cross(s, t), n, atol=1e-5, rtol=0)
    torch.testing.assert_close(local_to_world(torch.tensor([[0.0, 0.0, 1.0]]).expand(1000, 3), n), n)
