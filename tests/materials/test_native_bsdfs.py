"""The native materials (csrc/bsdf.h) against the tensor materials they follow, lane by lane.

Every material kind, both microfacet distributions, visible and plain normal sampling, textured
colours and roughness, two-sided materials and mixed batches: eval, pdf, sampled direction, weight,
pdf, validity and the delta flag. The two compute in float32 with different transcendental
functions (own polynomials against torch's), so values agree to float32 rounding: within
``RTOL``/``ATOL`` on at least 99.5% of the values, and within 200 times that on all of them (the
rough dielectric's transmission Jacobian ``(wo.m + eta wi.m)^2`` cancels near the critical angle,
measured up to 175 times over 12 seeds; the visible-normal warp is ill-conditioned near its rim,
``z = sqrt(1 - p1^2 - p2^2)``, where an ulp of
``cos phi`` moves a direction by up to 1e-3 at roughness 0.05; directions are compared with an
absolute 5e-5, measured: 99.5-100% of them within it). A discrete choice (lobe, validity) may differ
on the lanes whose uniform sits within rounding of the threshold: at most 1 lane in 2,000 here
(measured: none).
"""

from __future__ import annotations

import zlib

import pytest
import torch

from torchrt import native
from torchrt.materials.native import NativeMaterials
from torchrt.materials.table import MaterialTable
from torchrt.scene.specs import parse_material

pytestmark = pytest.mark.skipif(not native.available(), reason="no C++ compiler: the tensor path is all there is")

CHECKER = {"type": "checkerboard", "color0": [0.9, 0.6, 0.3], "color1": [0.1, 0.2, 0.4], "to_uv": [{"scale": 3}]}
ALPHA = {"type": "checkerboard", "color0": 0.05, "color1": 0.4, "to_uv": [{"scale": [2, 5]}]}

MATERIALS = {
    "diffuse": {"type": "diffuse", "reflectance": [0.7, 0.5, 0.2]},
    "diffuse_textured": {"type": "diffuse", "reflectance": CHECKER},
    "mirror": {"type": "conductor", "material": "none"},
    "gold": {"type": "conductor", "material": "Au"},
    "gold_textured": {"type": "conductor", "material": "Au", "specular_reflectance": CHECKER},
    "rough_copper_ggx": {"type": "roughconductor", "material": "Cu", "alpha": 0.3},
    "rough_ggx_plain_normals": {"type": "roughconductor", "alpha": 0.2, "sample_visible": False},
    "rough_beckmann": {"type": "roughconductor", "material": "Al", "alpha": 0.25, "distribution": "beckmann"},
    "rough_beckmann_plain": {"type": "roughconductor", "alpha": 0.4, "distribution": "beckmann",
                             "sample_visible": False},
    "rough_textured_alpha": {"type": "roughconductor", "material": "Cu", "alpha": ALPHA},
    "glass": {"type": "dielectric", "int_ior": 1.5},
    "glass_inverted": {"type": "dielectric", "int_ior": 1.0, "ext_ior": 1.33},
    "rough_glass": {"type": "roughdielectric", "int_ior": 1.5, "alpha": 0.2},
    "rough_glass_beckmann": {"type": "roughdielectric", "int_ior": 1.33, "alpha": 0.3, "distribution": "beckmann"},
    "rough_glass_plain": {"type": "roughdielectric", "int_ior": 1.5, "alpha": 0.15, "sample_visible": False},
    "rough_glass_textured": {"type": "roughdielectric", "alpha": ALPHA},
    "plastic": {"type": "plastic", "diffuse_reflectance": [0.2, 0.4, 0.8]},
    "plastic_textured": {"type": "plastic", "diffuse_reflectance": CHECKER},
    "rough_plastic": {"type": "roughplastic", "diffuse_reflectance": [0.6, 0.3, 0.1], "alpha": 0.2},
    "rough_plastic_beckmann": {"type": "roughplastic", "alpha": 0.3, "distribution": "beckmann"},
    "rough_plastic_textured": {"type": "roughplastic", "diffuse_reflectance": CHECKER, "alpha": 0.1},
    "twosided_diffuse": {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": [0.3, 0.6, 0.9]}},
    "twosided_rough": {"type": "twosided", "bsdf": {"type": "roughconductor", "alpha": ALPHA}},
}  # fmt: skip

#: float32 rounding of values built from a few dozen operations, some of them transcendental (own
#: polynomials in the kernel, torch's in the reference): relative, and absolute near zero.
RTOL, ATOL = 5e-5, 1e-6
#: Beckmann goes through erfc, erfinv and Newton steps in float64 on one side and torch's on the other.
RTOL_BECKMANN = 5e-4
#: Roughness 0.05 (the textured cases): near the lobe's peak the density's ``1 - cos^2 theta_m`` keeps
#: 2-3 digits in float32, so an ulp of the half vector moves the pdf by up to 2e-4 (measured 1.9e-4).
RTOL_SHARP = 3e-4
#: Lanes whose discrete choice may differ (a uniform within rounding of a threshold).
MAX_FLIPPED = 1 / 2000


def repr_alpha(name: str) -> str:
    """``"ALPHA"`` where the material's roughness is the textured one (down to 0.05)."""
    desc = MATERIALS[name]
    inner = desc.get("bsdf", desc)
    return "ALPHA" if inner.get("alpha") is ALPHA else ""


def _lanes(n: int, seed: int) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    wo = torch.nn.functional.normalize(torch.randn(n, 3, generator=g), dim=1)
    wi = torch.nn.functional.normalize(torch.randn(n, 3, generator=g), dim=1)
    up = torch.arange(n) % 4 != 0  # three quarters from above, a quarter from below (dielectrics, two-sided)
    wo[:, 2] = torch.where(up, wo[:, 2].abs(), -wo[:, 2].abs())
    wi[:, 2] = torch.where(torch.arange(n) % 3 != 0, wi[:, 2].abs(), -wi[:, 2].abs())
    uv = torch.rand(n, 2, generator=g) * 2 - 0.5
    return wo, wi, uv, torch.rand(n, generator=g), torch.rand(n, 2, generator=g)


def _close(
    got: torch.Tensor, want: torch.Tensor, rtol: float, what: str, mask: torch.Tensor | None = None, atol: float = ATOL
) -> None:
    """Within ``(atol, rtol)`` on 99.5% of the values and within 200 times that everywhere; same zeros."""
    if mask is not None:
        got, want = got[mask], want[mask]
    err = (got - want).abs()
    bound = atol + rtol * want.abs()
    tight = float((err <= bound).float().mean()) if err.numel() else 1.0
    worst = float((err / bound).max()) if err.numel() else 0.0
    assert tight >= 0.995 and worst <= 200, f"{what}: {tight:.2%} within tolerance, worst {worst:.1f}x it"
    assert torch.equal(got == 0, want == 0) or what.startswith("sample"), f"{what}: zeros differ"


@pytest.mark.parametrize("name", list(MATERIALS))
def test_eval_pdf_and_sample_follow_the_tensor_material(name):
    spec = parse_material(MATERIALS[name], name)
    table = MaterialTable([spec])
    nat = NativeMaterials(table)
    rtol = RTOL_BECKMANN if "beckmann" in name else (RTOL_SHARP if "ALPHA" in repr_alpha(name) else RTOL)
    n = 4000
    wo, wi, uv, u_lobe, u = _lanes(n, zlib.crc32(name.encode()) % 1000)
    mat = torch.zeros(n, dtype=torch.int64)
    uv_in = uv if table.has_textures else None
    f_t, pdf_t = table.eval_pdf(mat, wo, wi, uv=uv_in)
    f_n, pdf_n = nat.eval_pdf(mat, wo, wi, uv=uv_in)
    _close(f_n, f_t, rtol, "eval")
    _close(pdf_n, pdf_t, rtol, "pdf")
    s_t = table.sample(mat, wo, u_lobe, u, uv_in)
    s_n = nat.sample(mat, wo, u_lobe, u, uv_in)
    same = (s_t.valid == s_n.valid) & (s_t.delta == s_n.delta)
    # a flipped lobe choice shows as a far-off direction: count those lanes with the flags
    near = same & ((s_t.wi - s_n.wi).abs().amax(1) < 1e-3)
    assert (~near).float().mean() <= MAX_FLIPPED, f"{int((~near).sum())} of {n} lanes chose differently"
    _close(s_n.wi, s_t.wi, rtol, "sampled direction", near, atol=5e-5)
    # Delta lobes: weight and discrete pdf as the tensor sample has them. Other lobes: the tensor
    # table's eval and pdf at the native sample's own direction (an ulp of direction moves a sharp
    # lobe's pdf by more than an ulp: at roughness 0.05, 1e-5 of direction is 2e-4 of pdf).
    delta = near & s_n.delta
    _close(s_n.weight, s_t.weight, rtol, "sample weight (delta)", delta)
    _close(s_n.pdf, s_t.pdf, rtol, "sample pdf (delta)", delta)
    smooth = near & s_n.valid & ~s_n.delta
    f_at, pdf_at = table.eval_pdf(mat, wo, s_n.wi, uv=uv_in)
    _close(s_n.pdf, pdf_at, rtol, "sample pdf", smooth)
    _close(s_n.weight, f_at / pdf_at.clamp(min=1e-30)[:, None], max(rtol, 1e-4), "sample weight", smooth)
    assert bool(s_t.valid.any()), "the cases must exercise valid samples"
    _close(nat.albedo(mat, uv_in), table.albedo(mat, uv_in), RTOL, "albedo")
    _close(nat.albedo(mat, None), table.albedo(mat, None), RTOL, "albedo without uv")


def test_mixed_materials_in_one_batch_and_no_material():
    """A batch of every material at once (and material -1) equals the table lane by lane."""
    specs = [parse_material(d, k) for k, d in MATERIALS.items() if "beckmann" not in k]
    table = MaterialTable(specs)
    nat = NativeMaterials(table)
    n = 6000
    wo, wi, uv, u_lobe, u = _lanes(n, 5)
    mat = torch.randint(-1, len(specs), (n,), generator=torch.Generator().manual_seed(1))
    f_t, pdf_t = table.eval_pdf(mat, wo, wi, uv=uv)
    f_n, pdf_n = nat.eval_pdf(mat, wo, wi, uv=uv)
    _close(f_n, f_t, RTOL, "eval")
    _close(pdf_n, pdf_t, RTOL, "pdf")
    assert bool((f_n[mat < 0] == 0).all()) and bool((pdf_n[mat < 0] == 0).all())
    s_t, s_n = table.sample(mat, wo, u_lobe, u, uv), nat.sample(mat, wo, u_lobe, u, uv)
    agree = (s_t.valid == s_n.valid) & ((s_t.wi - s_n.wi).abs().amax(1) < 1e-3)
    assert (~agree).float().mean() <= MAX_FLIPPED
    _close(s_n.weight, s_t.weight, RTOL, "sample weight", agree)


def test_regularized_copies_sit_at_the_second_half():
    spec = parse_material(MATERIALS["glass"], "g")
    table = MaterialTable([spec]).with_regularized(0.1)
    nat = NativeMaterials(table)
    assert nat.count == 2 and nat.record.num_regularized_half == 1
    wo, wi, *_ = _lanes(500, 2)
    mat = torch.ones(500, dtype=torch.int64)  # the regularized copy: a rough dielectric
    _close(nat.eval_pdf(mat, wo, wi)[0], table.eval_pdf(mat, wo, wi)[0], RTOL, "regularized eval")


def test_bad_arguments_are_refused_before_any_pointer_is_used():
    nat = NativeMaterials(MaterialTable([parse_material(MATERIALS["diffuse"], "d")]))
    wo = torch.zeros(4, 3)
    with pytest.raises(ValueError, match=r"wi must be a \(4, 3\)"):
        nat.eval_pdf(torch.zeros(4, dtype=torch.int64), wo, torch.zeros(3, 3))
    with pytest.raises(native.NativeError, match="material id out of range"):
        nat.eval_pdf(torch.full((4,), 7, dtype=torch.int64), wo, wo)
