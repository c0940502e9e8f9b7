"""The Beckmann distribution: normalisation, visible-normal sampling against its pdf, every rough BSDF,
and agreement with Mitsuba 3 (whose default it is)."""

from __future__ import annotations

import math
import warnings

import pytest
import torch

from torchrt.materials import (
    rough_conductor_eval,
    rough_conductor_pdf,
    rough_conductor_sample,
)
from torchrt.materials.dielectric import rough_dielectric_eval, rough_dielectric_pdf, rough_dielectric_sample
from torchrt.materials.microfacet import beckmann_d, beckmann_g1, beckmann_lambda, microfacet_d
from torchrt.materials.plastic import rough_plastic_eval, rough_plastic_pdf, rough_plastic_sample
from torchrt.testing.chi2 import ChiSquareTest, SphericalDomain

F64 = torch.float64
RGB = torch.tensor([0.2, 0.4, 0.9], dtype=F64)
BK = "beckmann"


def sph(theta_deg: float, phi_deg: float, n: int = 1) -> torch.Tensor:
    t, p = math.radians(theta_deg), math.radians(phi_deg)
    return torch.tensor([[math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)]], dtype=F64).expand(n, 3)


@pytest.mark.parametrize("alpha", [0.05, 0.2, 0.6, 1.0])
def test_projected_density_integrates_to_one(alpha):
    # Midpoint rule in (cos theta, phi): integral of D(m) cos(theta) dm over the hemisphere.
    n = 200_000
    mu = (torch.arange(n, dtype=F64) + 0.5) / n
    m = torch.stack([torch.sqrt(1 - mu * mu), torch.zeros_like(mu), mu], 1)
    total = float((beckmann_d(m, alpha) * mu).sum() / n * 2 * math.pi)
    assert total == pytest.approx(1.0, rel=2e-3)


def test_lambda_limits_and_masking():
    w = torch.cat([sph(0, 0), sph(45, 0), sph(89.9, 0)])
    lam = beckmann_lambda(w, 0.3)
    assert float(lam[0]) == 0.0 and 0.0 < float(lam[1]) < float(lam[2])
    # Walter et al. 2007's rational approximation of G1 (what Mitsuba 3 evaluates) is within 0.4%.
    a = 1 / (0.3 * math.tan(math.radians(45)))
    approx = (3.535 * a + 2.181 * a * a) / (1 + 2.276 * a + 2.577 * a * a) if a < 1.6 else 1.0
    assert float(beckmann_g1(w, 0.3)[1]) == pytest.approx(approx, rel=4e-3)
    with pytest.raises(ValueError, match="available: beckmann, ggx"):
        microfacet_d(w, 0.3, "phong")


CONDUCTOR = [(a, t) for a in (0.1, 0.3, 0.7) for t in (0, 45, 80)]


@pytest.mark.parametrize(("alpha", "theta"), CONDUCTOR)
def test_conductor_chi2(alpha, theta):
    wo1 = sph(theta, 20)

    def sample(u):
        wi, _, _, ok, _ = rough_conductor_sample(alpha, wo1.expand(u.shape[0], 3), u, distribution=BK)
        return wi, ok.double()

    def pdf(wi):
        return rough_conductor_pdf(alpha, wo1.expand(wi.shape[0], 3), wi, distribution=BK)

    # The narrow lobe at alpha 0.1 needs finer sub-cells for the integrated pdf.
    ires = 12 if alpha < 0.2 else 6
    test = ChiSquareTest(SphericalDomain(), sample, pdf, sample_count=400_000, res=61, ires=ires, seed=3)
    assert test.run(significance=0.01, test_count=len(CONDUCTOR)), "\n".join(test.messages)


ROUGH = [(0.2, 1.5, 30), (0.5, 1.5, 75), (0.5, 1.5, 150), (0.4, 1 / 1.33, 160)]


@pytest.mark.parametrize(("alpha", "eta", "theta"), ROUGH)
def test_dielectric_chi2(alpha, eta, theta):
    wo1 = sph(theta, 20)

    def sample(u):
        s = rough_dielectric_sample(alpha, eta, wo1.expand(u.shape[0], 3), u[:, 2], u[:, :2], BK)
        return s.wi, s.valid.double()

    def pdf(wi):
        return rough_dielectric_pdf(alpha, eta, wo1.expand(wi.shape[0], 3), wi, BK)

    test = ChiSquareTest(SphericalDomain(), sample, pdf, sample_dim=3, sample_count=60_000, res=25, ires=16, seed=4)
    assert test.run(significance=0.01, test_count=len(ROUGH)), "\n".join(test.messages)


@pytest.mark.parametrize(("alpha", "theta"), [(0.1, 30), (0.7, 70)])
def test_plastic_chi2(alpha, theta):
    wo1 = sph(theta, 20)

    def sample(u):
        s = rough_plastic_sample(RGB, alpha, 1.5, wo1.expand(u.shape[0], 3), u[:, 2], u[:, :2], BK)
        return s.wi, s.valid.double()

    def pdf(wi):
        return rough_plastic_pdf(RGB, alpha, 1.5, wo1.expand(wi.shape[0], 3), wi, BK)

    test = ChiSquareTest(SphericalDomain(), sample, pdf, sample_dim=3, sample_count=60_000, res=25, ires=12, seed=6)
    assert test.run(significance=0.01, test_count=2), "\n".join(test.messages)


@pytest.mark.parametrize("alpha", [0.05, 0.3, 0.8])
def test_conductor_weight_is_eval_over_pdf_and_white_furnace(alpha):
    u = torch.rand(200_000, 2, generator=torch.Generator().manual_seed(1), dtype=F64)
    for theta in (0.0, 40.0, 80.0):
        wo = sph(theta, 0, u.shape[0])
        wi, w, p, ok, _ = rough_conductor_sample(alpha, wo, u, distribution=BK)
        torch.testing.assert_close(w[ok], rough_conductor_eval(alpha, wo[ok], wi[ok], distribution=BK) / p[ok][:, None])
        albedo = float(w[:, 0].mean())  # a perfect mirror's microfacets: single scattering loses energy, never gains
        assert 0.0 < albedo <= 1.0 + 3 * float(w[:, 0].std()) / math.sqrt(len(u))
        if alpha == 0.05 and theta < 50:
            assert albedo > 0.97


@pytest.fixture(scope="module")
def mitsuba():
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    return mi


def _mi_eval(mi, bsdf, wo, wi):
    si = mi.SurfaceInteraction3f()
    si.wi = mi.Vector3f(*wo[0].tolist())
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.n = mi.Normal3f(0, 0, 1)
    v = mi.Vector3f(*wi[0].tolist())
    return torch.tensor(list(bsdf.eval(mi.BSDFContext(), si, v)), dtype=F64), float(bsdf.pdf(mi.BSDFContext(), si, v))


PAIRS = [((30, 0), (30, 180)), ((60, 10), (20, 200)), ((10, 0), (70, 90)), ((45, 0), (50, 170))]
TRANSMIT = [((30, 0), (150, 180)), ((60, 10), (170, 200)), ((150, 0), (20, 180))]


@pytest.mark.parametrize("alpha", [0.1, 0.3, 0.6])
def test_values_agree_with_mitsuba_default_distribution(mitsuba, alpha):
    """Mitsuba 3 with no ``distribution`` given (Beckmann) against torchrt's Beckmann.

    Mitsuba evaluates G1 by Walter's rational approximation; torchrt by the exact erf form,
    so values agree to 1% (the approximation's error enters G1 twice), not to float precision.
    """
    mi = mitsuba
    eta, k = [0.2, 0.9, 1.1], [3.9, 2.45, 2.14]
    cond = mi.load_dict({"type": "roughconductor", "alpha": alpha, "eta": {"type": "rgb", "value": eta},
                         "k": {"type": "rgb", "value": k}})  # fmt: skip
    diel = mi.load_dict({"type": "roughdielectric", "alpha": alpha, "int_ior": 1.5, "ext_ior": 1.0})
    plas = mi.load_dict({"type": "roughplastic", "alpha": alpha, "int_ior": 1.5, "ext_ior": 1.0,
                         "diffuse_reflectance": {"type": "rgb", "value": RGB.tolist()}})  # fmt: skip
    e, kk = torch.tensor(eta, dtype=F64), torch.tensor(k, dtype=F64)
    checked = 0
    for a, b in PAIRS + TRANSMIT:
        wo, wi = sph(*a), sph(*b)
        cases = [(diel, rough_dielectric_eval(alpha, 1.5, wo, wi, BK)[0], rough_dielectric_pdf(alpha, 1.5, wo, wi, BK))]
        if (a, b) in PAIRS:
            cases += [
                (cond, rough_conductor_eval(alpha, wo, wi, e, kk, BK)[0], rough_conductor_pdf(alpha, wo, wi, BK)),
                (plas, rough_plastic_eval(RGB, alpha, 1.5, wo, wi, BK)[0],
                 rough_plastic_pdf(RGB, alpha, 1.5, wo, wi, BK)),
            ]
        for bsdf, f, p in cases:
            value, pdf = _mi_eval(mi, bsdf, wo, wi)
            torch.testing.assert_close(f, value, rtol=1e-2, atol=1e-6)
            assert float(p[0]) == pytest.approx(pdf, rel=1e-2, abs=1e-6)
            checked += float(value.max()) > 1e-4
    assert checked >= 8


def test_material_table_renders_beckmann_without_a_warning():
    from torchrt.materials.table import MaterialTable
    from torchrt.scene.specs import parse_material

    spec = parse_material({"type": "roughconductor", "alpha": 0.3, "distribution": BK, "material": "Au"}, "m")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table = MaterialTable([spec])
    wo, wi = sph(30, 0, 4), sph(40, 170, 4)
    want = rough_conductor_eval(0.3, wo, wi, spec.params["eta"].double(), spec.params["k"].double(), BK)
    torch.testing.assert_close(table.eval(torch.zeros(4, dtype=torch.long), wo, wi), want * spec.params[
        "specular_reflectance"].double())


SAMPLE_ALL = [("conductor", "ggx", 0.3, 40), ("conductor", BK, 0.5, 70), ("dielectric", BK, 0.4, 30),
              ("dielectric", "ggx", 0.3, 140), ("plastic", BK, 0.3, 50)]  # fmt: skip


@pytest.mark.parametrize(("kind", "dist", "alpha", "theta"), SAMPLE_ALL)
def test_sampling_all_normals_chi2(kind, dist, alpha, theta):
    """Mitsuba's ``sample_visible = false``: normals drawn by D(m) cos(theta_m), with its own density."""
    wo1 = sph(theta, 20)

    def sample(u):
        wo = wo1.expand(u.shape[0], 3)
        if kind == "conductor":
            wi, _, _, ok, _ = rough_conductor_sample(alpha, wo, u[:, :2], distribution=dist, visible=False)
            return wi, ok.double()
        if kind == "dielectric":
            s = rough_dielectric_sample(alpha, 1.5, wo, u[:, 2], u[:, :2], dist, visible=False)
        else:
            s = rough_plastic_sample(RGB, alpha, 1.5, wo, u[:, 2], u[:, :2], dist, visible=False)
        return s.wi, s.valid.double()

    def pdf(wi):
        wo = wo1.expand(wi.shape[0], 3)
        if kind == "conductor":
            return rough_conductor_pdf(alpha, wo, wi, dist, visible=False)
        if kind == "dielectric":
            return rough_dielectric_pdf(alpha, 1.5, wo, wi, dist, visible=False)
        return rough_plastic_pdf(RGB, alpha, 1.5, wo, wi, dist, visible=False)

    test = ChiSquareTest(SphericalDomain(), sample, pdf, sample_dim=3, sample_count=100_000, res=25, ires=16, seed=8)
    assert test.run(significance=0.01, test_count=len(SAMPLE_ALL)), "\n".join(test.messages)


def test_sampling_all_normals_weights_are_eval_over_pdf():
    u = torch.rand(50_000, 3, generator=torch.Generator().manual_seed(9), dtype=F64)
    wo = sph(35, 10, u.shape[0])
    wi, w, p, ok, _ = rough_conductor_sample(0.3, wo, u[:, :2], distribution=BK, visible=False)
    torch.testing.assert_close(w[ok], rough_conductor_eval(0.3, wo[ok], wi[ok], distribution=BK) / p[ok][:, None])
    s = rough_dielectric_sample(0.3, 1.5, wo, u[:, 2], u[:, :2], BK, visible=False)
    v = s.valid
    want = rough_dielectric_eval(0.3, 1.5, wo[v], s.wi[v], BK) / s.pdf[v][:, None]
    torch.testing.assert_close(s.weight[v], want)
    # the same expected albedo as visible-normal sampling (both unbiased), within noise
    vis = rough_dielectric_sample(0.3, 1.5, wo, u[:, 2], u[:, :2], BK)
    a, b = s.weight[:, 0], vis.weight[:, 0]
    assert abs(float(a.mean() - b.mean())) < 4 * float((a.var() / len(a) + b.var() / len(b)).sqrt())


def test_pdf_without_visible_sampling_agrees_with_mitsuba(mitsuba):
    mi = mitsuba
    for dist, rtol in (("ggx", 2e-5), (BK, 1e-2)):
        cond = mi.load_dict({"type": "roughconductor", "alpha": 0.3, "distribution": dist, "sample_visible": False})
        plas = mi.load_dict({"type": "roughplastic", "alpha": 0.3, "distribution": dist, "sample_visible": False,
                             "diffuse_reflectance": {"type": "rgb", "value": RGB.tolist()}})  # fmt: skip
        for a, b in PAIRS:
            wo, wi = sph(*a), sph(*b)
            _, pdf = _mi_eval(mi, cond, wo, wi)
            assert float(rough_conductor_pdf(0.3, wo, wi, dist, visible=False)[0]) == pytest.approx(pdf, rel=rtol)
            _, pdf = _mi_eval(mi, plas, wo, wi)
            eta = 1.49 / 1.000277  # Mitsuba: polypropylene in air
            got = float(rough_plastic_pdf(RGB, 0.3, eta, wo, wi, dist, visible=False)[0])
            assert got == pytest.approx(pdf, rel=max(rtol, 2e-5))
