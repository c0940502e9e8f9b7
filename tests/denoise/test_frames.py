from __future__ import annotations

import pytest
import torch

from denoise import CHANNELS, check_frame, demodulate, demodulate_frame, remodulate, remodulate_frame


def test_smoke_returns_batch_and_size(scene):
    frame, _ = scene(0, size=16)
    assert check_frame(frame, required=("color", "depth", "normal")) == (1, 16, 16)


def test_every_contract_channel_has_a_count():
    assert CHANNELS["motion"] == 2 and CHANNELS["depth"] == 1 and CHANNELS["color"] == 3


def test_missing_required_channel_names_it(scene):
    frame, _ = scene(0, size=8)
    del frame["normal"]
    with pytest.raises(ValueError, match=r"lacks required channel.*normal"):
        check_frame(frame, required=("color", "normal"))


@pytest.mark.parametrize("name", ["color", "albedo", "normal", "depth", "motion", "mesh_id"])
def test_wrong_channel_count_names_channel_and_expected_count(scene, name):
    frame, _ = scene(0, size=8)
    c = CHANNELS[name]
    frame[name] = torch.zeros(1, c + 1, 8, 8)
    with pytest.raises(ValueError, match=rf"channel '{name}' must have {c} channel.*got shape \[1, {c + 1}, 8, 8\]"):
        check_frame(frame)


def test_size_mismatch_names_both_channels(scene):
    frame, _ = scene(0, size=8)
    frame["depth"] = torch.ones(1, 1, 8, 9)
    with pytest.raises(ValueError, match=r"'depth' has batch and size \[1, 8, 9\].*'color' has \[1, 8, 8\]"):
        check_frame(frame)


def test_wrong_rank(scene):
    frame, _ = scene(0, size=8)
    frame["color"] = frame["color"][0]
    with pytest.raises(ValueError, match="'color' must have 3 channels"):
        check_frame(frame)


@pytest.mark.parametrize("name", ["color", "albedo", "normal", "emission", "motion"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_colour_or_guide_is_rejected(scene, name, bad):
    frame, _ = scene(0, size=8)
    frame[name] = frame[name].clone()
    frame[name][0, 0, 3, 3] = bad
    with pytest.raises(ValueError, match=f"'{name}' has non-finite"):
        check_frame(frame)


def test_depth_inf_is_allowed_but_nan_and_neg_inf_are_not(scene):
    frame, _ = scene(0, size=8)
    assert torch.isinf(frame["depth"]).any()  # the sky
    check_frame(frame)
    for bad in (float("nan"), float("-inf")):
        frame["depth"] = frame["depth"].clone()
        frame["depth"][0, 0, 5, 5] = bad
        with pytest.raises(ValueError, match="'depth' has NaN or -inf"):
            check_frame(frame)


def test_position_may_be_inf_only_on_background(scene):
    frame, _ = scene(0, size=16)
    pos = torch.zeros(1, 3, 16, 16)
    pos[:, :, torch.isinf(frame["depth"][0, 0])] = float("inf")
    frame["position"] = pos
    check_frame(frame)
    frame["position"] = pos.clone()
    frame["position"][0, 0, 15, 15] = float("inf")  # a surface pixel
    with pytest.raises(ValueError, match="'position' has non-finite values where 'depth' is finite"):
        check_frame(frame)


def test_integer_mesh_id_is_accepted_and_unknown_channels_ignored(scene):
    frame, _ = scene(0, size=8)
    frame["mesh_id"] = frame["mesh_id"].long()
    frame["my_aov"] = torch.zeros(1, 7, 2, 2)  # a name outside the contract
    check_frame(frame)


def test_not_a_mapping():
    with pytest.raises(ValueError, match="mapping"):
        check_frame(torch.zeros(1, 3, 2, 2))  # type: ignore[arg-type]


def test_demodulate_round_trip_and_passthrough():
    g = torch.Generator().manual_seed(0)
    color = torch.rand(2, 3, 5, 5, generator=g)
    albedo = torch.rand(2, 3, 5, 5, generator=g)
    albedo[:, :, 0] = 0.0  # black: passes through
    illum = demodulate(color, albedo)
    assert torch.isfinite(illum).all()
    assert torch.equal(illum[:, :, 0], color[:, :, 0])
    torch.testing.assert_close(remodulate(illum, albedo), color)


def test_emission_is_split_off_and_added_back(scene):
    frame, _ = scene(0, size=64)
    illum = demodulate_frame(frame)
    light = frame["emission"][0, 0] > 0
    assert light.any()
    assert torch.all(illum[0, :, light] == 0)  # the light's own radiance is not filtered
    torch.testing.assert_close(remodulate_frame(illum, frame), frame["color"])


def test_frame_without_albedo_or_emission_is_colour_itself():
    frame = {"color": torch.rand(1, 3, 4, 4)}
    assert torch.equal(demodulate_frame(frame), frame["color"])
    assert torch.equal(remodulate_frame(frame["color"], frame), frame["color"])
