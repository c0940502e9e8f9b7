"""Rendering with the film: adaptive sampling, clamping, regularization, outliers, checkpoints and resume."""

from __future__ import annotations

import pytest
import torch

from torchrt import render
from torchrt.camera import PerspectiveCamera
from torchrt.film.adaptive import AdaptiveOptions, plan_budget
from torchrt.rendering import RenderInterrupted
from torchrt.scene import Scene
from torchrt.scene.specs import parse_emitter, parse_material


def _room(mirror: bool = False) -> Scene:
    """A floor, a small bright quad light and a sphere (diffuse or mirror)."""
    scene = Scene()
    diffuse = parse_material({"type": "diffuse", "reflectance": 0.6}, "m")
    floor = torch.tensor([[-2.0, 0, -2], [2, 0, -2], [2, 0, 2], [-2, 0, 2]])
    scene.add_mesh(floor, torch.tensor([[0, 2, 1], [0, 3, 2]]), material=diffuse)
    light = torch.tensor([[-0.1, 1.5, -0.1], [0.1, 1.5, -0.1], [0.1, 1.5, 0.1], [-0.1, 1.5, 0.1]])
    scene.add_mesh(light, torch.tensor([[0, 1, 2], [0, 2, 3]]), material=diffuse,
                   emitter=parse_emitter({"type": "area", "radiance": 60.0}, "e", ("area",)))  # fmt: skip
    sphere = parse_material({"type": "conductor", "material": "none"}, "s") if mirror else diffuse
    scene.add_sphere([0.5, 0.4, 0.0], 0.4, material=sphere)
    scene.camera = PerspectiveCamera.from_look_at([0, 1.2, 3.0], [0, 0.3, 0], [0, 1, 0], 45.0, 16, 12)
    return scene


def test_plan_budget_spends_exactly_and_in_proportion() -> None:
    err = torch.tensor([0.0, 1.0, 3.0, 0.0])
    n = plan_budget(err, 10)
    assert int(n.sum()) == 10 and n.tolist()[2] > n.tolist()[1] > n.tolist()[0] >= 0
    assert int(plan_budget(torch.zeros(5), 7).sum()) == 7


@pytest.mark.parametrize("pooled", [False, True])
def test_budget_mode_spends_exactly_its_budget_and_favours_noisy_pixels(pooled: bool) -> None:
    scene = _room()
    out = render(scene, spp=8, adaptive=AdaptiveOptions(mode="budget", min_spp=2, passes=3, pooled=pooled), seed=1)
    spp = out["spp"]
    assert int(spp.sum()) == 8 * 16 * 12
    # The noisiest pixels (by the final estimate) took more samples than the quietest.
    err = out["relative_variance"].mean(1)
    hi, lo = err > err.quantile(0.9), err <= err.quantile(0.1)
    assert float(spp[hi.unsqueeze(1)].mean()) > float(spp[lo.unsqueeze(1)].mean())


def test_quality_mode_stops_below_target_or_at_max() -> None:
    scene = _room()
    opts = AdaptiveOptions(mode="quality", target=2e-3, min_spp=4, max_spp=64, step=4)
    seen = []
    out = render(scene, spp=4, adaptive=opts, seed=2, callback=seen.append)
    spp = out["spp"][0, 0]
    assert int(spp.min()) >= 4 and int(spp.max()) <= 64 and int(spp.max()) > int(spp.min())
    last = seen[-1]
    done = last.error[0, 0] <= opts.target
    assert bool((done | (spp >= 64)).all())
    assert all(i.active.dtype == torch.bool for i in seen) and seen[0].active.all()


def test_clamping_bounds_every_sample() -> None:
    scene = _room(mirror=True)
    out = render(scene, spp=16, seed=3, clamp=0.5, clamp_mode="channel")
    assert float(out["color"].max()) <= 0.5 + 1e-6
    lum = render(scene, spp=16, seed=3, clamp=0.5)["color"]
    w = torch.tensor([0.2126, 0.7152, 0.0722]).view(1, 3, 1, 1)
    assert float((lum * w).sum(1).max()) <= 0.5 + 1e-5


def test_clamping_indirect_only_keeps_direct_light() -> None:
    scene = _room()
    plain = render(scene, spp=8, seed=4, integrator="direct")["color"]
    clamped = render(scene, spp=8, seed=4, integrator="direct", clamp=1e-3, clamp_indirect_only=True)["color"]
    torch.testing.assert_close(clamped, plain)  # direct lighting has no indirect part to clamp


def test_regularization_leaves_scenes_without_delta_lobes_unchanged() -> None:
    scene = _room()
    a = render(scene, spp=4, seed=5)["color"]
    b = render(scene, spp=4, seed=5, regularize=0.3)["color"]
    assert torch.equal(a, b)


FLOOR, SPHERE = 0, 2  # shape ids of _room


def test_regularization_changes_only_paths_that_meet_the_mirror_after_a_rough_bounce() -> None:
    """Regularization roughens a delta lobe only after a non-delta bounce (Kaplanyan and Dachsbacher 2013).

    At depth 2 (camera -> mirror -> light) nothing is regularized; at depth 3 only camera -> floor -> mirror ->
    light is, so only floor pixels may change (seed 7: 6 of 103), never the mirror's own.
    """
    scene = _room(mirror=True)
    kw = {"spp": 8, "seed": 7}
    a, b = render(scene, max_depth=2, **kw)["color"], render(scene, max_depth=2, regularize=0.3, **kw)["color"]
    assert torch.equal(a, b)
    a, b = render(scene, max_depth=3, **kw), render(scene, max_depth=3, regularize=0.3, **kw)
    changed = (a["color"] != b["color"]).any(1)[0]
    first_hit = a["mesh_id"][0, 0]
    assert int(changed.sum()) > 0 and bool((first_hit[changed] == FLOOR).all()), first_hit[changed]
    assert bool((first_hit == SPHERE).any()) and torch.isfinite(b["color"]).all()


@pytest.mark.parametrize("method", ["zirr", "decoro"])
def test_outlier_methods_remove_fireflies_and_leave_the_rest(method: str) -> None:
    """Seed 7 has no firefly: the image stays as it is. Seed 10 has two caustic fireflies (3.8 where the rest is at
    most 0.2): those two pixels change, and the image mean comes back to within 6% of the clean one's (measured:
    zirr 3.4%, decoro 0.6%)."""
    scene = _room(mirror=True)
    clean = render(scene, spp=16, seed=7)["color"]
    torch.testing.assert_close(render(scene, spp=16, seed=7, outliers=method)["color"], clean, rtol=0.0, atol=1e-6)
    plain = render(scene, spp=16, seed=10)["color"]
    out = render(scene, spp=16, seed=10, outliers=method)["color"]
    changed = (out - plain).abs().amax(1) > 1e-6
    assert int(changed.sum()) == 2 and float(plain.max()) > 3.0 and float(out.max()) < 0.5
    assert abs(float(out.mean()) / float(clean.mean()) - 1) < 0.06


def test_a_resumed_render_equals_the_uninterrupted_one_bit_for_bit(tmp_path) -> None:
    scene = _room()
    full = render(scene, spp=12, seed=8, batch_lanes=16 * 12 * 4)
    ck = tmp_path / "render.ckpt.exr"

    def stop(info) -> None:
        if info.index == 1:
            raise KeyboardInterrupt

    with pytest.raises(RenderInterrupted) as caught:
        render(scene, spp=12, seed=8, batch_lanes=16 * 12 * 4, checkpoint=ck, callback=stop)
    assert caught.value.checkpoint == ck and ck.is_file()
    assert int(caught.value.partial["spp"].max()) == 8  # two passes of 4 samples were done
    resumed = render(scene, spp=12, seed=8, batch_lanes=16 * 12 * 4, resume=ck)
    for name in full:
        assert torch.equal(full[name], resumed[name]), name


def test_resume_refuses_a_different_render(tmp_path) -> None:
    scene = _room()
    ck = tmp_path / "a.exr"
    render(scene, spp=2, seed=1, checkpoint=ck)
    with pytest.raises(ValueError, match="different render"):
        render(scene, spp=2, seed=2, resume=ck)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"clamp": 0.0}, "clamp"), ({"clamp_mode": "max"}, "clamp_mode"), ({"outliers": "median"}, "outliers"),
     ({"adaptive": "fast"}, "adaptive mode"), ({"regularize": 2.0}, "regularize")],
)  # fmt: skip
def test_bad_arguments_are_named(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        render(_room(), spp=2, **kwargs)
