"""The path and direct integrators: furnaces with closed-form answers, strategy agreement, contracts."""

from __future__ import annotations

import math

import pytest
import torch
import trimesh

from torchrt import render
from torchrt.camera import PerspectiveCamera
from torchrt.scene import Scene
from torchrt.scene.specs import parse_emitter, parse_material


def _inside_sphere(albedo: float, radiance: float, res: int = 12) -> Scene:
    """A closed, inward-facing, fully emissive diffuse polyhedron with the camera at its centre."""
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    faces = torch.as_tensor(mesh.faces.copy())[:, [0, 2, 1]]  # flip: normals point inwards
    scene = Scene()
    scene.add_mesh(
        torch.as_tensor(mesh.vertices.copy()), faces,
        material=parse_material({"type": "diffuse", "reflectance": albedo}, "m"),
        emitter=parse_emitter({"type": "area", "radiance": radiance}, "e", allowed=("area",)),
    )  # fmt: skip
    scene.camera = PerspectiveCamera.from_look_at([0, 0, 0], [0, 0, -1], [0, 1, 0], 60.0, res, res)
    return scene


def _furnace_value(albedo: float, radiance: float, max_depth: int) -> float:
    """``Le (1 + a + ... + a^(D-1))``: every vertex emits ``Le`` and reflects a fraction ``a``."""
    return radiance * (1 - albedo**max_depth) / (1 - albedo)


@pytest.mark.parametrize("light_sampler", ["uniform", "power", "bvh"])
@pytest.mark.parametrize("sampler", ["independent", "stratified", "halton", "sobol", "pmj02", "zsobol"])
def test_furnace_inside_emissive_sphere_within_one_percent(light_sampler: str, sampler: str) -> None:
    scene = _inside_sphere(0.5, 1.0)
    out = render(scene, spp=64, integrator="path", sampler=sampler, max_depth=6, light_sampler=light_sampler)
    mean = float(out["color"].mean())
    expected = _furnace_value(0.5, 1.0, 6)
    assert abs(mean / expected - 1) < 0.01, (mean, expected)


@pytest.mark.parametrize("strategy", ["mis", "light", "bsdf"])
def test_furnace_every_strategy(strategy: str) -> None:
    scene = _inside_sphere(0.7, 2.0, res=10)
    out = render(scene, spp=64, integrator="path", max_depth=4, strategy=strategy)
    assert abs(float(out["color"].mean()) / _furnace_value(0.7, 2.0, 4) - 1) < 0.015


def test_max_depth_one_shows_emitters_only_and_exactly() -> None:
    scene = _inside_sphere(0.5, 1.5, res=6)
    out = render(scene, spp=2, integrator="path", max_depth=1)
    torch.testing.assert_close(out["color"], torch.full_like(out["color"], 1.5))
    assert torch.equal(out["emission"], torch.full_like(out["emission"], 1.5))


def test_direct_is_two_vertices_of_the_furnace() -> None:
    scene = _inside_sphere(0.5, 1.0, res=10)
    out = render(scene, spp=64, integrator="direct")
    assert abs(float(out["color"].mean()) / 1.5 - 1) < 0.01


def _area_light_room() -> Scene:
    scene = Scene()
    floor = torch.tensor([[-2.0, 0, -2], [2, 0, -2], [2, 0, 2], [-2, 0, 2]])
    diffuse = parse_material({"type": "diffuse", "reflectance": 0.6}, "m")
    scene.add_mesh(floor, torch.tensor([[0, 2, 1], [0, 3, 2]]), material=diffuse)
    light = torch.tensor([[-0.3, 1.0, -0.3], [0.3, 1.0, -0.3], [0.3, 1.0, 0.3], [-0.3, 1.0, 0.3]])
    scene.add_mesh(
        light, torch.tensor([[0, 1, 2], [0, 2, 3]]), material=diffuse,
        emitter=parse_emitter({"type": "area", "radiance": 5.0}, "e", allowed=("area",)),
    )  # fmt: skip
    scene.add_sphere([0.6, 0.3, 0.2], 0.3, material=parse_material({"type": "roughconductor", "alpha": 0.3}, "c"))
    scene.camera = PerspectiveCamera.from_look_at([0, 2.5, 3.0], [0, 0, 0], [0, 1, 0], 50.0, 16, 12)
    return scene


def test_light_and_bsdf_sampling_estimate_the_same_direct_lighting() -> None:
    scene = _area_light_room()
    means = {}
    for strategy in ("light", "bsdf", "mis"):
        out = render(scene, spp=256, integrator="direct", strategy=strategy, hide_emitters=True)
        means[strategy] = float(out["color"].mean())
    ref = means["mis"]
    assert ref > 0
    for m in means.values():
        assert abs(m / ref - 1) < 0.03, means


def test_mis_has_lower_variance_than_bsdf_sampling_for_a_small_light() -> None:
    scene = _area_light_room()
    var = {}
    for strategy in ("bsdf", "mis"):
        a = render(scene, spp=8, integrator="direct", strategy=strategy, seed=1)["color"]
        b = render(scene, spp=8, integrator="direct", strategy=strategy, seed=2)["color"]
        var[strategy] = float((a - b).pow(2).mean())
    assert var["mis"] < 0.5 * var["bsdf"], var


def test_channels_and_no_nan() -> None:
    scene = _area_light_room()
    out = render(scene, spp=2, integrator="path")
    assert set(out) >= {"color", "albedo", "normal", "depth", "position", "mesh_id", "emission", "spp"}
    for name in out:
        if name != "depth":
            assert torch.isfinite(out[name]).all(), name
    hit = out["mesh_id"] >= 0
    assert torch.isinf(out["depth"][~hit]).all() and torch.isfinite(out["depth"][hit]).all()
    n = out["normal"].norm(dim=1, keepdim=True)
    torch.testing.assert_close(n[hit], torch.ones_like(n[hit]))


def test_same_seed_same_image_and_batching_does_not_matter() -> None:
    scene = _area_light_room()
    a = render(scene, spp=4, integrator="path", seed=3)["color"]
    b = render(scene, spp=4, integrator="path", seed=3, batch_lanes=200)["color"]
    assert torch.equal(a, b)


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [("strategy", "nee", "strategy"), ("max_depth", 0, "max_depth"), ("light_sampler", "x", "light_sampler"),
     ("sphere_sampling", "y", "sphere_sampling"), ("bogus", 1, "bogus")],
)  # fmt: skip
def test_bad_options_are_named(option: str, value: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        render(_area_light_room(), spp=1, integrator="path", **{option: value})


def _mirror_facing_light() -> Scene:
    """A mirror quad that fills a narrow view, with a radiance-3 sphere light behind the camera."""
    scene = Scene()
    mirror = parse_material({"type": "conductor", "material": "none"}, "m")
    quad = torch.tensor([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    scene.add_mesh(quad, torch.tensor([[0, 1, 2], [0, 2, 3]]), material=mirror)
    scene.add_sphere([0.0, 0.0, 5.0], 1.0, emitter=parse_emitter({"type": "area", "radiance": 3.0}, "e", ("area",)))
    scene.camera = PerspectiveCamera.from_look_at([0, 0, 2], [0, 0, 0], [0, 1, 0], 10.0, 4, 4)
    return scene


def test_mirror_reflects_emitter_without_mis() -> None:
    """A delta BSDF sees emitters through BSDF sampling only (weight 1): a mirror shows the light."""
    scene = _mirror_facing_light()
    out = render(scene, spp=4, integrator="path", max_depth=3)
    torch.testing.assert_close(out["color"], torch.full_like(out["color"], 3.0))
    assert math.isfinite(float(out["color"].sum()))


def test_hide_specular_emitters_hides_the_lights_mirror_image_only() -> None:
    """hide_emitters=True hides what the camera sees directly; "specular" also the mirror image of the light."""
    scene = _mirror_facing_light()
    shown = render(scene, spp=2, max_depth=3, hide_emitters=True)
    hidden = render(scene, spp=2, max_depth=3, hide_emitters="specular")
    torch.testing.assert_close(shown["color"], torch.full_like(shown["color"], 3.0))
    assert float(hidden["color"].abs().max()) == 0.0
    assert torch.equal(shown["normal"], hidden["normal"]) and torch.equal(shown["albedo"], hidden["albedo"])
    diffuse = _area_light_room()  # no delta surfaces: "specular" changes nothing
    a = render(diffuse, spp=2, seed=3, hide_emitters=True)["color"]
    assert torch.equal(a, render(diffuse, spp=2, seed=3, hide_emitters="specular")["color"])
    with pytest.raises(ValueError, match="hide_emitters"):
        render(scene, spp=1, hide_emitters="mirrors")


def _sphere_under_environment(albedo: float, emitter: dict) -> Scene:
    """A convex diffuse sphere under an environment: every point sees only sky, so ``L = albedo * L_env``."""
    from torchrt.scene.specs import EmitterSpec

    scene = Scene()
    scene.add_sphere([0.0, 0.0, 0.0], 1.0, material=parse_material({"type": "diffuse", "reflectance": albedo}, "m"))
    if emitter.get("type") == "constant":
        scene.emitters = [parse_emitter(emitter, "env")]
    else:
        scene.emitters = [EmitterSpec("envmap", emitter)]
    # A narrow view of the sphere's centre only: every pixel hits it.
    scene.camera = PerspectiveCamera.from_look_at([0, 0, 4], [0, 0, 0], [0, 1, 0], 10.0, 10, 10)
    return scene


@pytest.mark.parametrize("light_sampler", ["uniform", "power", "bvh"])
@pytest.mark.parametrize("strategy", ["mis", "light", "bsdf"])
def test_white_furnace_constant_environment(light_sampler: str, strategy: str) -> None:
    scene = _sphere_under_environment(0.8, {"type": "constant", "radiance": 2.0})
    out = render(scene, spp=64, integrator="path", max_depth=3, light_sampler=light_sampler, strategy=strategy)
    assert abs(float(out["color"].mean()) / 1.6 - 1) < 0.01


def test_furnace_with_a_uniform_environment_map(tmp_path) -> None:
    from torchrt.io.exr import write_exr

    img = torch.full((1, 3, 16, 32), 1.5)
    write_exr(tmp_path / "flat.exr", {"color": img})
    spec = {"filename": str(tmp_path / "flat.exr"), "scale": 1.0, "to_world": None}
    scene = _sphere_under_environment(0.5, spec)
    out = render(scene, spp=64, integrator="path", max_depth=3)
    assert abs(float(out["color"].mean()) / 0.75 - 1) < 0.01


@pytest.mark.parametrize(
    "material",
    [{"type": "dielectric", "int_ior": 1.5}, {"type": "roughdielectric", "alpha": 0.3, "int_ior": 1.5},
     {"type": "plastic", "diffuse_reflectance": 0.5}, {"type": "roughplastic", "alpha": 0.2},
     {"type": "twosided", "bsdf": {"type": "diffuse"}}],
)  # fmt: skip
def test_every_material_renders_finite_and_lit(material: dict) -> None:
    scene = _sphere_under_environment(0.5, {"type": "constant", "radiance": 1.0})
    scene.materials[0] = parse_material(material, "m")
    out = render(scene, spp=4, integrator="path", max_depth=6)
    c = out["color"]
    assert torch.isfinite(c).all() and float(c.mean()) > 0.05


def test_glass_sphere_under_uniform_sky_is_invisible_on_average() -> None:
    """A lossless dielectric in a uniform environment: radiance is conserved along every path (L = L_env)."""
    scene = _sphere_under_environment(0.5, {"type": "constant", "radiance": 1.0})
    scene.materials[0] = parse_material({"type": "dielectric", "int_ior": 1.5}, "m")
    out = render(scene, spp=64, integrator="path", max_depth=-1)
    assert abs(float(out["color"].mean()) - 1.0) < 0.02


def test_hidden_emitters_leave_nothing_in_the_emission_channel() -> None:
    """The emission channel is what the colour holds of the first hit's emission: zero where emitters are hidden,
    so that ``color - emission`` (what denoisers demodulate) stays the lighting either way."""
    scene = Scene()
    scene.add_sphere([0.0, 0.0, 0.0], 1.0, emitter=parse_emitter({"type": "area", "radiance": 3.0}, "e", ("area",)))
    scene.camera = PerspectiveCamera.from_look_at([0, 0, 4], [0, 0, 0], [0, 1, 0], 10.0, 4, 4)  # sees only the light
    seen = render(scene, spp=2, max_depth=3)
    hidden = render(scene, spp=2, max_depth=3, hide_emitters=True)
    torch.testing.assert_close(seen["emission"], torch.full_like(seen["emission"], 3.0))
    assert float(hidden["emission"].abs().max()) == 0.0
