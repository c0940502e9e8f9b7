"""Every golden render matches its stored image in every channel (torchrt.testing.golden).

At the per-channel tolerance of ``TOLERANCES`` by default, bit for bit with
``TORCHRT_GOLDEN_EXACT=1``. The tolerance is tight enough to see a real change: another seed and
a 0.1% change of one material's colour both fail it.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from torchrt.io import read_exr
from torchrt.testing.golden import EXACT_ENV, GOLDEN_CASES, TOLERANCES, GoldenCase, compare, render_case

GOLDEN = Path(__file__).resolve().parent / "data" / "golden"
CASES = {c.name: c for c in GOLDEN_CASES}


def _failures(got, want, **kwargs) -> list[str]:
    return [d.message() for d in compare(got, want, **kwargs) if not d.ok]


@pytest.mark.parametrize("case", GOLDEN_CASES, ids=[c.name for c in GOLDEN_CASES])
def test_render_matches_golden(case):
    stored = read_exr(GOLDEN / f"{case.name}.exr")
    bad = _failures(render_case(case), stored)
    assert not bad, f"{case.name}:\n" + "\n".join(bad)


def test_every_channel_has_a_tolerance():
    from torchrt.channels import CHANNELS

    assert set(TOLERANCES) == set(CHANNELS)


# --- the comparison can fail -------------------------------------------------------------------


@pytest.fixture(scope="module")
def cornell():
    case = CASES["cornell_path_sobol"]
    return case, read_exr(GOLDEN / f"{case.name}.exr")


def test_another_seed_fails(cornell):
    case, stored = cornell
    other = GoldenCase(case.name, case.scene, {**case.kwargs, "seed": 1})
    bad = {d.name: d for d in compare(render_case(other), stored) if not d.ok}
    assert {"color", "variance", "moments"} <= set(bad)
    assert bad["color"].count > 0.5 * bad["color"].total  # most pixels, not a stray value


def test_a_material_changed_by_a_tenth_of_a_percent_fails(cornell):
    """A subtle bug: the red wall's reflectance 0.1% higher (seen directly and through indirect light)."""
    case, stored = cornell

    def brighter():
        from dataclasses import replace

        scene = case.scene()
        red = scene.materials[3]
        assert red.type == "diffuse" and red.params["reflectance"][0] > 0.5 > red.params["reflectance"][1]
        scene.materials[3] = replace(red, params={**red.params, "reflectance": red.params["reflectance"] * 1.001})
        return scene

    bad = {d.name: d for d in compare(render_case(GoldenCase(case.name, brighter, case.kwargs)), stored) if not d.ok}
    assert "color" in bad, "a 0.1% change of a material passed the golden tolerance"


def test_one_value_out_of_tolerance_is_reported(cornell):
    _, stored = cornell
    got = {k: v.clone() for k, v in stored.items()}
    got["color"][0, 1, 5, 7] *= 1 + 1e-3
    got["variance"][0, 0, 2, 3] = float("nan")
    diffs = {d.name: d for d in compare(got, stored)}
    assert [d.name for d in diffs.values() if not d.ok] == ["color", "variance"]
    color = diffs["color"]
    assert (color.count, color.worst) == (1, (0, 1, 5, 7))
    assert color.got == pytest.approx(color.want * 1.001)
    message = color.message()
    assert "channel 'color': 1 of 1296 values out of tolerance (rtol 0.0001" in message
    assert "worst at {'b': 0, 'c': 1, 'y': 5, 'x': 7}" in message and "allowed" in message
    assert diffs["variance"].nonfinite == 1 and "NaN or inf" in diffs["variance"].message()


def test_rounding_noise_passes_and_exact_mode_sees_it(cornell, monkeypatch):
    """Differences of the size measured across CPUs pass; TORCHRT_GOLDEN_EXACT=1 refuses one ulp."""
    _, stored = cornell
    got = {k: v.clone() for k, v in stored.items()}
    color = got["color"]
    color[0, 0, 3, 3] = torch.nextafter(color[0, 0, 3, 3], torch.tensor(float("inf")))
    got["motion"] = got["motion"] + 4e-15  # a static camera's vectors
    assert not _failures(got, stored)
    assert _failures(got, stored, exact=True) and _failures({**stored, "motion": got["motion"]}, stored, exact=True)
    monkeypatch.setenv(EXACT_ENV, "1")
    assert _failures(got, stored)
    assert not _failures(stored, stored)
    monkeypatch.setenv(EXACT_ENV, "0")
    assert not _failures(got, stored)


def test_nan_and_inf_must_match():
    want = {"depth": torch.tensor([[[[1.0, float("inf"), float("nan")]]]])}
    assert not _failures({"depth": want["depth"].clone()}, want)
    assert _failures({"depth": torch.tensor([[[[1.0, 3.0, float("nan")]]]])}, want)
    assert _failures({"depth": torch.tensor([[[[1.0, float("-inf"), float("nan")]]]])}, want)
    assert _failures({"depth": torch.tensor([[[[1.0, float("inf"), 2.0]]]])}, want)
    with pytest.raises(ValueError, match="set of channels"):
        compare({"color": want["depth"]}, want)


def test_a_written_golden_image_reads_back_bit_for_bit(tmp_path):
    """scripts/make_golden.py's path: render, write_exr, read_exr gives the render's every bit."""
    from torchrt.io import write_exr

    got = render_case(CASES["eyelight_bunny"])
    back = read_exr(write_exr(tmp_path / "eyelight_bunny.exr", got))
    assert not _failures(got, back, exact=True)
