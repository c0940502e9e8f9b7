"""The material table: lanes grouped by material kind give what each material's BSDF gives alone."""

from __future__ import annotations

import torch

from torchrt.materials.table import MaterialTable
from torchrt.sampling.warps import square_to_uniform_sphere
from torchrt.scene.specs import parse_material

SPECS = [
    {"type": "diffuse", "reflectance": [0.2, 0.4, 0.6]},
    {"type": "diffuse", "reflectance": 0.9},
    {"type": "roughconductor", "alpha": 0.3, "material": "Au"},
    {"type": "roughconductor", "alpha": 0.3, "material": "Cu"},
    {"type": "roughconductor", "alpha": 0.1, "material": "Au"},
    {"type": "plastic", "diffuse_reflectance": [0.7, 0.1, 0.1]},
    {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": 0.3}},
]


def _directions(n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return square_to_uniform_sphere(torch.rand(n, 2, generator=g, dtype=torch.float64))


def test_kinds_share_one_bsdf_and_match_single_material_tables() -> None:
    specs = [parse_material(s, f"m{i}") for i, s in enumerate(SPECS)]
    table = MaterialTable(specs)
    # diffuse, rough conductor (alpha 0.3), rough conductor (alpha 0.1), plastic, twosided diffuse.
    assert table.num_kinds == 5
    n = 4000
    mat = torch.arange(n) % (len(specs) + 1) - 1  # -1 (no material) included
    wo, wi = _directions(n, 1), _directions(n, 2)
    u = torch.rand(n, 3, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    f, pdf = table.eval_pdf(mat, wo, wi)
    s = table.sample(mat, wo, u[:, 0], u[:, 1:])
    for m, spec in enumerate(specs):
        lanes = (mat == m).nonzero().flatten()
        alone = MaterialTable([spec])
        zero = torch.zeros_like(lanes)
        torch.testing.assert_close(f[lanes], alone.eval(zero, wo[lanes], wi[lanes]), rtol=1e-12, atol=1e-15)
        torch.testing.assert_close(pdf[lanes], alone.pdf(zero, wo[lanes], wi[lanes]), rtol=1e-12, atol=1e-15)
        ref = alone.sample(zero, wo[lanes], u[lanes, 0], u[lanes, 1:])
        for got, want in zip(s, ref, strict=True):
            torch.testing.assert_close(got[lanes], want, rtol=1e-12, atol=1e-15)
    none = mat < 0
    assert not f[none].any() and not pdf[none].any() and not s.valid[none].any()


def test_single_kind_batch_is_shaded_in_place() -> None:
    specs = [parse_material({"type": "diffuse", "reflectance": [0.1 * i, 0.5, 0.2]}, f"m{i}") for i in range(10)]
    table = MaterialTable(specs)
    assert table.num_kinds == 1
    mat = torch.arange(100) % 10
    wo, wi = _directions(100, 4).abs(), _directions(100, 5).abs()
    f = table.eval(mat, wo, wi)
    want = torch.stack([specs[int(m)].params["reflectance"].double() for m in mat]) * (wi[:, 2:] / torch.pi)
    torch.testing.assert_close(f, want)


def test_plastics_of_one_kind_sample_as_they_do_alone():
    """Two plastic colours share a kind; each lane's sampling weights use its own colour, not the batch's."""
    rough = {"type": "roughplastic", "alpha": 0.3}
    specs = [parse_material({"type": "plastic", "diffuse_reflectance": [0.9, 0.9, 0.9]}, "a"),
             parse_material({**rough, "diffuse_reflectance": [0.05, 0.1, 0.05]}, "b"),
             parse_material({"type": "plastic", "diffuse_reflectance": [0.05, 0.05, 0.1]}, "c"),
             parse_material({**rough, "diffuse_reflectance": [0.8, 0.6, 0.9]}, "d")]  # fmt: skip
    table = MaterialTable(specs)
    assert table.num_kinds == 2
    n = 3000
    mat = torch.arange(n) % 4
    wo, wi = _directions(n, 6).abs(), _directions(n, 7).abs()
    u = torch.rand(n, 3, generator=torch.Generator().manual_seed(8), dtype=torch.float64)
    pdf = table.eval_pdf(mat, wo, wi)[1]
    s = table.sample(mat, wo, u[:, 0], u[:, 1:])
    for m, spec in enumerate(specs):
        lanes = (mat == m).nonzero().flatten()
        alone = MaterialTable([spec])
        zero = torch.zeros_like(lanes)
        torch.testing.assert_close(pdf[lanes], alone.pdf(zero, wo[lanes], wi[lanes]), rtol=1e-12, atol=1e-15)
        ref = alone.sample(zero, wo[lanes], u[lanes, 0], u[lanes, 1:])
        torch.testing.assert_close(s.pdf[lanes], ref.pdf, rtol=1e-12, atol=1e-15)
