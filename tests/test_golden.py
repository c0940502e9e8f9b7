"""Every golden render equals its stored image in every channel, bit for bit (torchrt.testing.golden)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from torchrt.io import read_exr
from torchrt.testing.golden import GOLDEN_CASES, render_case

GOLDEN = Path(__file__).resolve().parent / "data" / "golden"


@pytest.mark.parametrize("case", GOLDEN_CASES, ids=[c.name for c in GOLDEN_CASES])
def test_render_equals_golden(case):
    stored = read_exr(GOLDEN / f"{case.name}.exr")
    got = render_case(case)
    assert sorted(got) == sorted(stored), "the set of channels changed"
    for name, want in stored.items():
        value = got[name].float()
        same_nan = bool((torch.isnan(value) == torch.isnan(want)).all())
        same = torch.equal(value, want) or (same_nan and torch.equal(value.nan_to_num(0.0), want.nan_to_num(0.0)))
        assert same, f"{case.name}: channel {name!r} differs ({int((value != want).sum())} values)"
