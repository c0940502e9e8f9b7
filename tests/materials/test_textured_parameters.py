"""Textures on every parameter that takes one: plastic and conductor colours, roughness, the G-buffer.

The oracle for each: a textured material, shaded lane by lane, equals the untextured material whose
parameter is the texture's value at that lane's uv.
"""

from __future__ import annotations

import pytest
import torch

from torchrt.materials.table import MaterialTable
from torchrt.materials.textures import LUMINANCE, eval_texture, eval_texture_1
from torchrt.scene.specs import SpecError, parse_emitter, parse_material

CHECKER = {"type": "checkerboard", "color0": [0.9, 0.6, 0.3], "color1": [0.1, 0.2, 0.4], "to_uv": [{"scale": 3}]}
ALPHA = {"type": "checkerboard", "color0": 0.05, "color1": 0.4, "to_uv": [{"scale": [2, 5]}]}


def _lanes(n: int = 256, seed: int = 0) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    wo = torch.nn.functional.normalize(torch.randn(n, 3, generator=g, dtype=torch.float64), dim=1)
    wi = torch.nn.functional.normalize(torch.randn(n, 3, generator=g, dtype=torch.float64), dim=1)
    wo[:, 2] = wo[:, 2].abs() + 0.05
    wo = torch.nn.functional.normalize(wo, dim=1)
    uv = torch.rand(n, 2, generator=g, dtype=torch.float64)
    u_lobe, u = torch.rand(n, generator=g, dtype=torch.float64), torch.rand(n, 2, generator=g, dtype=torch.float64)
    return wo, wi, uv, u_lobe, u


@pytest.mark.parametrize(("desc", "name"), [
    ({"type": "plastic", "diffuse_reflectance": CHECKER}, "diffuse_reflectance"),
    ({"type": "roughplastic", "diffuse_reflectance": CHECKER, "alpha": 0.2}, "diffuse_reflectance"),
    ({"type": "conductor", "material": "Au", "specular_reflectance": CHECKER}, "specular_reflectance"),
    ({"type": "roughconductor", "material": "Cu", "specular_reflectance": CHECKER}, "specular_reflectance"),
    ({"type": "roughconductor", "material": "Al", "alpha": ALPHA, "distribution": "beckmann"}, "alpha"),
    ({"type": "roughconductor", "alpha": ALPHA, "distribution": "ggx"}, "alpha"),
    ({"type": "roughdielectric", "alpha": ALPHA}, "alpha"),
    ({"type": "twosided", "bsdf": {"type": "roughconductor", "alpha": ALPHA}}, "alpha"),
])  # fmt: skip
def test_textured_material_equals_the_plain_one_at_each_lane(desc, name):
    spec = parse_material(desc, "m")
    inner = spec.params["bsdf"] if spec.type == "twosided" else spec
    tex = inner.params[name]
    table = MaterialTable([spec])
    assert table.has_textures
    wo, wi, uv, u_lobe, u = _lanes()
    if spec.type == "twosided":
        wo = torch.where(torch.arange(len(wo))[:, None] % 2 == 0, wo, -wo)  # both sides
    mat = torch.zeros(len(wo), dtype=torch.int64)
    f, pdf = table.eval_pdf(mat, wo, wi, uv=uv)
    s = table.sample(mat, wo, u_lobe, u, uv=uv)
    value = (eval_texture_1 if name == "alpha" else eval_texture)(tex, uv)
    for i in range(0, len(wo), 17):
        v = value[i]
        plain = {**desc}
        target = plain if spec.type != "twosided" else {**desc["bsdf"]}
        target[name] = float(v) if name == "alpha" else v.tolist()
        if spec.type == "twosided":
            plain = {"type": "twosided", "bsdf": target}
        one = MaterialTable([parse_material(plain, "plain")])
        z = torch.zeros(1, dtype=torch.int64)
        f1, pdf1 = one.eval_pdf(z, wo[i : i + 1], wi[i : i + 1])
        s1 = one.sample(z, wo[i : i + 1], u_lobe[i : i + 1], u[i : i + 1])
        torch.testing.assert_close(f[i : i + 1], f1, rtol=1e-6, atol=1e-7)
        torch.testing.assert_close(pdf[i : i + 1], pdf1, rtol=1e-6, atol=1e-7)
        torch.testing.assert_close(s.wi[i : i + 1], s1.wi, rtol=1e-6, atol=1e-7)
        torch.testing.assert_close(s.weight[i : i + 1], s1.weight, rtol=1e-6, atol=1e-7)


def test_a_textured_roughness_changes_the_image_of_its_lanes():
    """Different alpha per lane: the lanes of the rough squares differ from those of the smooth ones."""
    spec = parse_material({"type": "roughconductor", "alpha": ALPHA}, "m")
    wo = torch.tensor([[0.0, 0.0, 1.0]] * 2, dtype=torch.float64)
    uv = torch.tensor([[0.1, 0.05], [0.1, 0.15]], dtype=torch.float64)  # checker cells of different parity
    f = MaterialTable([spec]).eval(torch.zeros(2, dtype=torch.int64), wo, wo, uv=uv)
    alphas = eval_texture_1(spec.params["alpha"], uv)
    assert sorted(alphas.tolist()) == pytest.approx([0.05, 0.4])
    assert float((f[0] - f[1]).abs().max()) > 1.0  # the mirror-like lobe peaks far higher


def test_float_lookups_are_luminance_and_follow_mitsubas_checkerboard():
    """Mitsuba 3's checkerboard ``eval_1`` swaps the colours of its ``eval``; torchrt agrees with it."""
    tex = parse_material({"type": "diffuse", "reflectance": CHECKER}, "m").params["reflectance"]
    uv = torch.tensor([[0.1, 0.1], [0.1, 0.25]], dtype=torch.float64)  # x3: same side / different sides
    colour = eval_texture(tex, uv)
    lum = torch.tensor(LUMINANCE, dtype=torch.float64)
    torch.testing.assert_close(colour[0].float(), torch.tensor([0.9, 0.6, 0.3]))  # eval: color0 on the same side
    torch.testing.assert_close(eval_texture_1(tex, uv), colour.flip(0) @ lum)  # eval_1: the other colour


def test_textured_g_buffer_albedo_of_plastics_and_conductors():
    plastic = parse_material({"type": "plastic", "diffuse_reflectance": CHECKER}, "p")
    gold = parse_material({"type": "conductor", "material": "Au", "specular_reflectance": CHECKER}, "c")
    plain_gold = parse_material({"type": "conductor", "material": "Au"}, "g")
    table = MaterialTable([plastic, gold])
    uv = torch.tensor([[0.1, 0.1], [0.1, 0.25]], dtype=torch.float64)
    albedo = table.albedo(torch.tensor([0, 1]), uv)
    tex = eval_texture(plastic.params["diffuse_reflectance"], uv)
    torch.testing.assert_close(albedo[0], tex[0].float())
    torch.testing.assert_close(albedo[1], (tex[1] * plain_gold.albedo.double()).float())


@pytest.mark.parametrize(("desc", "message"), [
    ({"type": "roughplastic", "alpha": ALPHA}, r"roughness cannot be a texture .*roughconductor, roughdielectric"),
    ({"type": "plastic", "diffuse_reflectance": {**CHECKER, "color0": 1.5}}, r"color0: must be <= 1"),
    ({"type": "roughconductor", "alpha": {"type": "marble"}}, r"m.alpha.type: unknown texture 'marble'"),
    ({"type": "dielectric", "int_ior": CHECKER}, r"m.int_ior"),
])  # fmt: skip
def test_textures_where_none_can_go_are_refused(desc, message):
    with pytest.raises(SpecError, match=message):
        parse_material(desc, "m")


def test_textured_emitter_radiance_is_refused_with_the_key():
    with pytest.raises(SpecError, match=r"shapes\[0\].emitter.radiance: a textured radiance is not supported"):
        parse_emitter({"type": "area", "radiance": CHECKER}, "shapes[0].emitter", allowed=("area",))
