from __future__ import annotations

import json
import math

import pytest
import torch

from torchrt.cli import main
from torchrt.sampling.samplers import Sampler
from torchrt.study import all_lessons, high_frequency_fraction, l2_star_discrepancy, run_study


@pytest.fixture(scope="module")
def quick_results(tmp_path_factory):
    cache = tmp_path_factory.mktemp("refs")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TORCHRT_COMPILE", "auto")  # the references trace millions of rays: compile large batches
        return run_study(quick=True, cache_dir=cache), cache


#: Lessons whose effect the quick study does not reproduce (none now); their rows would be printed
#: with "NO" and their numbers recorded, but their direction not asserted.
NOT_YET_REPRODUCED: set[str] = set()


def test_every_lesson_direction_agrees(quick_results):
    results, _ = quick_results
    assert [r.lesson for r in results] == list(all_lessons())
    assert "L17" in all_lessons()  # registered by the denoise package
    bad = [(r.lesson, r.torchrt_figure) for r in results if not r.agrees and r.lesson not in NOT_YET_REPRODUCED]
    assert not bad, bad
    for r in results:
        assert r.numbers and all(math.isfinite(v) for v in r.numbers.values()), r.lesson
    by = {r.lesson: r for r in results}
    assert by["L1"].numbers["variance_ratio"] > 1.2
    assert -1.3 < by["L2"].numbers["variance_slope"] < -0.7
    assert by["L5"].numbers["variance_ratio_16spp"] > 1.2
    # low discrepancy gains more where less of the image is penumbra (the back-lit bunny)
    assert by["L5"].numbers["variance_ratio_16spp_back_lit"] > by["L5"].numbers["variance_ratio_16spp"]
    assert by["L3"].numbers["variance_ratio"] > 1.5  # cone sampling of sphere lights
    assert by["L4"].numbers["variance_ratio"] > 1.0 and by["L4"].numbers["many_lights_256_ratio"] > 2.0
    assert by["L4"].numbers["many_lights_split_variance_ratio"] > 1.5  # splitting in NEE, 8 lights per vertex
    assert by["L12"].numbers["relative_variance_ratio"] > 1.5  # the light in the corner is harder
    assert by["L18"].numbers["variance_ratio"] > 3.0
    assert by["L18"].numbers["factor_sobol_bunny"] == pytest.approx(by["L5"].numbers["variance_ratio_16spp"])
    assert 3.0 < by["L18"].numbers["product_of_lessons"] < by["L18"].numbers["variance_ratio"]
    assert by["L10"].numbers["error_ratio"] > 1.1  # budget-driven beats uniform at equal samples
    assert by["L10"].numbers["quality_spp"] < by["L10"].numbers["uniform_spp_equal"]
    assert by["L11"].numbers["correlation_pooled"] > by["L11"].numbers["correlation_pixel"]
    assert by["L14"].numbers["variance_ratio"] > 3.0 and 0.8 < by["L14"].numbers["energy_kept"] < 1.0
    assert by["L14"].numbers["fireflies_64"] > by["L14"].numbers["fireflies_16"] > 0  # more spp, more at first
    assert max(by["L15"].numbers[f"variance_ratio_{m}"] for m in ("decoro", "zirr")) > 2.0
    assert by["L16"].numbers["variance_ratio"] > 3.0
    assert by["L13"].numbers["six"] == pytest.approx(17.5) and by["L13"].numbers["twelve"] == pytest.approx(9.25)


def test_references_are_cached_and_reused(quick_results):
    _, cache = quick_results
    files = sorted(cache.glob("ao_bunny-*.exr"))
    assert len(files) == 1  # one reference serves L1, L2, L8
    assert len(sorted(cache.glob("two_sphere_lights-*.exr"))) == 1  # and one serves L3, L4, L18
    again = run_study(["L2"], quick=True, cache_dir=cache)
    assert again[0].numbers["variance_slope"] == pytest.approx(
        next(r for r in quick_results[0] if r.lesson == "L2").numbers["variance_slope"]
    )
    assert (cache / "patterns" / "pattern_sobol.png").is_file()


def test_metrics_can_fail():
    # Controls: white noise has about 3/4 of its energy above half Nyquist; a smooth ramp has almost none.
    g = torch.Generator().manual_seed(0)
    assert high_frequency_fraction(torch.rand(64, 64, generator=g)) > 0.6
    ramp = torch.linspace(0, 1, 64)[None, :].expand(64, 64)
    assert high_frequency_fraction(ramp) < 0.05
    clumped = torch.full((64, 2), 0.5) + torch.rand(64, 2, generator=g) * 0.01
    spread = torch.cat([Sampler("sobol", spp=64).get_2d(torch.tensor([0]), i, 0) for i in range(64)])
    assert l2_star_discrepancy(clumped) > 5 * l2_star_discrepancy(spread)


def test_cli_study_json(tmp_path, capsys):
    out = tmp_path / "study.json"
    assert main(["study", "--quick", "--lesson", "L6", "--lesson", "L13", "--json", str(out),
                 "--cache-dir", str(tmp_path)]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "| L6 | 32 points |" in text and "| L13 |" in text
    rows = json.loads(out.read_text())
    assert [r["lesson"] for r in rows] == ["L6", "L13"] and all(r["agrees"] for r in rows)
    with pytest.raises(ValueError, match="unknown lesson 'L99'; available: L1"):
        run_study(["L99"])


def test_a_reference_follows_its_scene_file(tmp_path, monkeypatch):
    """The reference cache key includes the scene file's content: an edited scene is rendered again."""
    import shutil

    from torchrt import study
    from torchrt.study import core

    scenes = tmp_path / "scenes"
    shutil.copytree(core.SCENES_DIR, scenes, ignore=shutil.ignore_patterns("*.obj", "validation", "textures"))
    (scenes / "meshes").mkdir(exist_ok=True)
    monkeypatch.setattr(core, "SCENES_DIR", scenes)
    monkeypatch.setattr("torchrt.scene.builtin.SCENES_DIR", scenes)
    first = study.reference("two_sphere_lights", (8, 6), 2, tmp_path / "cache", integrator="direct")
    study.reference("two_sphere_lights", (8, 6), 2, tmp_path / "cache", integrator="direct")
    assert len(list((tmp_path / "cache").glob("*.exr"))) == 1
    text = (scenes / "two_sphere_lights.json").read_text()
    (scenes / "two_sphere_lights.json").write_text(text.replace('"seed": 0', '"seed": 1') + "\n")
    study.reference("two_sphere_lights", (8, 6), 2, tmp_path / "cache", integrator="direct")
    assert len(list((tmp_path / "cache").glob("*.exr"))) == 2
    assert first.shape == (1, 3, 6, 8)
