from __future__ import annotations

import math

import pytest
import torch

from torchrt.geometry.frame import local_to_world, orthonormal_basis
from torchrt.lights import (
    point_light_sample,
    sphere_area_pdf,
    sphere_area_sample,
    sphere_cone_pdf,
    sphere_cone_sample,
    triangle_area_pdf,
    triangle_area_sample,
)
from torchrt.testing.chi2 import ChiSquareTest, SphericalDomain

F64 = torch.float64
P = torch.tensor([[0.1, -0.2, 0.0]], dtype=F64)
C, R = torch.tensor([[0.3, 0.4, 2.0]], dtype=F64), torch.tensor([0.6], dtype=F64)
TRI = [torch.tensor([v], dtype=F64) for v in ([-1.0, -0.5, 1.5], [1.2, -0.3, 1.8], [0.1, 1.1, 1.2])]


def _expand(n, *ts):
    return [t.expand(n, *t.shape[1:]) for t in ts]


def _local(w: torch.Tensor, axis: torch.Tensor) -> torch.Tensor:
    """Directions in the frame whose +z is ``axis`` (so a cone about ``axis`` has a rim of constant cos theta)."""
    s, t = orthonormal_basis(axis.expand(len(w), 3))
    return torch.stack([(w * s).sum(1), (w * t).sum(1), (w * axis).sum(1)], 1)


def _world(v: torch.Tensor, axis: torch.Tensor) -> torch.Tensor:
    return local_to_world(v, axis.expand(len(v), 3))


def test_sphere_cone_direction_chi2():
    # A radius that puts the cone's rim, cos theta = -1 + 2 * 99 / 101 in the light's frame, on a cell edge.
    d = float((C - P).norm())
    cos_max = -1 + 2 * 99 / 101
    r = torch.tensor([d * math.sqrt(1 - cos_max**2)], dtype=F64)
    axis = torch.nn.functional.normalize(C - P, dim=1)[0]

    def sample_dirs(u):
        s = sphere_cone_sample(*_expand(len(u), P, C), r.expand(len(u)), u)
        return _local(s.wi, axis), s.valid.to(F64)

    pdf = lambda v: sphere_cone_pdf(*_expand(len(v), P, C), r.expand(len(v)), _world(v, axis))  # noqa: E731
    test = ChiSquareTest(SphericalDomain(), sample_dirs, pdf, sample_count=500_000, res=101, ires=4, seed=4)
    assert test.run(significance=0.01, test_count=2), "\n".join(test.messages)


def test_sphere_area_points_chi2():
    # Area sampling in its own measure: the sampled points' normals are uniform over the visible cap,
    # n . (p - c)/|p - c| > r/d (the direction density has a 1/cos singularity at the silhouette that
    # no cell grid integrates well). r/d = -1 + 2 * 33 / 51 puts the cap's edge on a cell edge.
    d = float((C - P).norm())
    r = torch.tensor([d * (-1 + 2 * 33 / 51)], dtype=F64)
    to_p = torch.nn.functional.normalize(P - C, dim=1)[0]

    def sample_normals(u):
        s = sphere_area_sample(*_expand(len(u), P, C), r.expand(len(u)), u)
        return _local(s.normal, to_p), s.valid.to(F64)

    pdf = lambda v: torch.where(v[:, 2] > float(r[0]) / d, 1 / (4 * math.pi), 0.0)  # noqa: E731
    test = ChiSquareTest(SphericalDomain(), sample_normals, pdf, sample_count=500_000, res=51, ires=4, seed=4)
    assert test.run(significance=0.01, test_count=2), "\n".join(test.messages)


@pytest.mark.parametrize("name", ["sphere_cone", "sphere_area", "triangle_area"])
def test_pdf_function_matches_sample_pdf(name):
    u = torch.rand(20_000, 2, generator=torch.Generator().manual_seed(9), dtype=F64)
    n = len(u)
    if name == "triangle_area":
        s = triangle_area_sample(*_expand(n, P, *TRI), u)
        pdf = triangle_area_pdf(*_expand(n, P, *TRI), s.wi)
    else:
        sample, pdf_fn = (
            (sphere_cone_sample, sphere_cone_pdf) if name == "sphere_cone" else (sphere_area_sample, sphere_area_pdf)
        )
        s = sample(*_expand(n, P, C), R.expand(n), u)
        pdf = pdf_fn(*_expand(n, P, C), R.expand(n), s.wi)
    ok = s.valid & (s.pdf < 1e6)  # away from the silhouette's singularity
    torch.testing.assert_close(pdf[ok], s.pdf[ok], rtol=1e-6, atol=0)


def _polygon_irradiance(p: torch.Tensor, verts: list[torch.Tensor], normal: torch.Tensor) -> float:
    """Lambert's formula: irradiance at p (surface normal ``normal``) from a unit-radiance polygon."""
    total = 0.0
    for i in range(len(verts)):
        a = torch.nn.functional.normalize(verts[i] - p, dim=1)[0]
        b = torch.nn.functional.normalize(verts[(i + 1) % len(verts)] - p, dim=1)[0]
        theta = math.acos(float((a * b).sum().clamp(-1, 1)))
        g = torch.nn.functional.normalize(torch.linalg.cross(a, b), dim=0)
        total += theta * float((g * normal).sum())
    return abs(total) / 2


def test_triangle_area_sampling_matches_lambert_polygon_irradiance():
    n = 400_000
    u = torch.rand(n, 2, generator=torch.Generator().manual_seed(10), dtype=F64)
    s = triangle_area_sample(*_expand(n, P, *TRI), u)
    up = torch.tensor([0.0, 0.0, 1.0], dtype=F64)
    contrib = torch.where(s.valid, (s.wi @ up).clamp(min=0) / s.pdf.clamp(min=1e-300), torch.zeros(1, dtype=F64))
    exact = _polygon_irradiance(P, TRI, up)
    assert float(contrib.mean()) == pytest.approx(exact, abs=4 * float(contrib.std()) / math.sqrt(n))


def test_sphere_strategies_give_the_same_irradiance_and_cone_wins_l3():
    # Irradiance at a point facing the centre of a sphere of unit radiance: E = pi (r/d)^2 (exact).
    p = torch.zeros(1, 3, dtype=F64)
    c, r = torch.tensor([[0.0, 0.0, 3.0]], dtype=F64), torch.tensor([0.5], dtype=F64)
    exact = math.pi * (0.5 / 3.0) ** 2
    n = 400_000
    u = torch.rand(n, 2, generator=torch.Generator().manual_seed(5), dtype=F64)
    est = {}
    for name, fn in (("area", sphere_area_sample), ("cone", sphere_cone_sample)):
        s = fn(*_expand(n, p, c), r.expand(n), u)
        contrib = torch.where(s.valid, s.wi[:, 2].clamp(min=0) / s.pdf.clamp(min=1e-300), torch.zeros(1, dtype=F64))
        est[name] = (float(contrib.mean()), float(contrib.var()))
        assert est[name][0] == pytest.approx(exact, abs=4 * math.sqrt(est[name][1] / n))
    assert est["area"][1] > 5 * est["cone"][1]  # L3: sampling the cone has far lower variance


def test_cone_fallback_inside_and_rim_point_on_sphere():
    inside = sphere_cone_sample(C, C, R, torch.tensor([[0.3, 0.7]], dtype=F64))
    assert bool(inside.valid.all()) and float(inside.pdf[0]) > 0
    g = torch.Generator().manual_seed(6)
    u = torch.rand(10_000, 2, generator=g, dtype=F64)
    u[:, 0] = 1.0 - 1e-12  # the cone's rim
    s = sphere_cone_sample(*_expand(len(u), P, C), R.expand(len(u)), u)
    torch.testing.assert_close((s.point - C).norm(dim=1), R.expand(len(u)), atol=1e-6, rtol=0)
    assert not torch.isnan(s.point).any()


def test_point_light_and_degenerate_triangle():
    s = point_light_sample(P, torch.tensor([[0.1, 0.8, 0.0]], dtype=F64))
    assert s.is_delta and float(s.dist[0]) == pytest.approx(1.0) and s.wi.tolist() == [[0.0, 1.0, 0.0]]
    z = torch.zeros(1, 3, dtype=F64)
    t = triangle_area_sample(P, z, z, z, torch.tensor([[0.5, 0.5]], dtype=F64))
    assert not bool(t.valid[0]) and float(t.pdf[0]) == 0.0 and not torch.isnan(t.pdf).any()


def test_a_ray_that_hits_the_sphere_gets_the_cone_pdf_even_at_the_silhouette():
    """The MIS weight of a BSDF-sampled hit needs the light's pdf of that direction; at the silhouette the
    cone test of :func:`sphere_cone_pdf` fails by rounding for rays that do hit (a zero pdf gave such hits
    the full MIS weight: fireflies, found in L18). :func:`sphere_cone_pdf_of_hit` skips the test."""
    from torchrt.geometry.spheres import intersect_spheres
    from torchrt.lights.sampling import sphere_cone_pdf_of_hit

    g = torch.Generator().manual_seed(3)
    n = 50000
    p = torch.randn(n, 3, generator=g)
    c = p + torch.nn.functional.normalize(torch.randn(n, 3, generator=g), dim=1) * 3.0
    r = torch.rand(n, generator=g) * 0.3 + 0.02
    axis = torch.nn.functional.normalize(c - p, dim=1)
    # directions within 1e-7 of the cone's rim, in cos: about half of them hit the sphere
    cos_max = torch.sqrt(1 - r**2 / ((c - p) ** 2).sum(1))
    s, t = orthonormal_basis(axis)
    phi = torch.rand(n, generator=g) * 2 * math.pi
    cos_t = (cos_max + (torch.rand(n, generator=g) - 0.5) * 1e-7).clamp(max=1.0)
    sin_t = torch.sqrt(1 - cos_t**2)
    wi = torch.nn.functional.normalize(
        (s * torch.cos(phi)[:, None] + t * torch.sin(phi)[:, None]) * sin_t[:, None] + axis * cos_t[:, None], dim=1
    )
    hit, dist = intersect_spheres(p, wi, c, r, torch.zeros(n), torch.full((n,), math.inf))
    assert int(hit.sum()) > 1000
    x = p + dist.nan_to_num(posinf=0.0)[:, None] * wi
    cos_l = ((x - c) / r[:, None] * wi).sum(1).abs()
    dist2 = (dist.nan_to_num(posinf=0.0)) ** 2
    of_hit = sphere_cone_pdf_of_hit(p, c, r, dist2, cos_l)[hit]
    tested = sphere_cone_pdf(p, c, r, wi)[hit]
    assert bool((of_hit > 0).all())
    assert int((tested == 0).sum()) > 0  # the cone test does fail for some hits here
    cone = of_hit[tested > 0]
    torch.testing.assert_close(cone, tested[tested > 0])
    # from inside the sphere: the area-sampling density the sampler falls back to there
    center, radius = torch.tensor([[0.0, 1.0, 0.0]]), torch.tensor([0.05])
    inside = sphere_cone_pdf_of_hit(center + 0.01, center, radius, torch.tensor([0.0016]), torch.tensor([0.8]))
    torch.testing.assert_close(inside, torch.tensor([0.0016 / (0.8 * 4 * math.pi * 0.05**2)]))
