from __future__ import annotations

import pytest
import torch

from denoise import METHODS, OIDN, make_method, relmse, run


def test_registry_names():
    assert list(METHODS) == ["noisy", "temporal", "atrous", "bilateral", "svgf", "asvgf", "oidn", "temporal_oidn"]


def test_unknown_method_lists_the_names():
    with pytest.raises(ValueError, match="unknown denoising method 'nlm'; available: noisy, temporal, atrous"):
        make_method("nlm")


def _hostile_frame(h=16, w=16):
    """Zero albedo, zero normals and infinite depth on half the image, a black pixel, a very bright pixel."""
    depth = torch.full((1, 1, h, w), float("inf"))
    depth[..., :, 8:] = 3.0
    color = torch.rand(1, 3, h, w, generator=torch.Generator().manual_seed(0))
    color[..., 0, 0] = 0.0
    color[..., 5, 12] = 1e4
    return {
        "color": color,
        "albedo": torch.zeros(1, 3, h, w),
        "normal": torch.zeros(1, 3, h, w),
        "depth": depth,
        "mesh_id": torch.where(torch.isinf(depth), -1.0, 2.0),
        "motion": torch.zeros(1, 2, h, w),
        "variance": torch.zeros(1, 3, h, w),
    }


@pytest.mark.parametrize("name", [n for n in METHODS if n != "oidn"])
def test_no_method_outputs_nan(name, sequence):
    frames, _ = sequence(3, size=16, velocity=1.0)
    frames = [*frames, _hostile_frame(), _hostile_frame()]
    m = make_method(name)
    for f in frames:
        out = m(f)
        assert out.shape == f["color"].shape and torch.isfinite(out).all()


@pytest.mark.parametrize("name", [n for n in METHODS if n not in ("noisy", "oidn")])
def test_every_filter_reduces_error(name, sequence):
    frames, refs = sequence(4, size=32)
    outs = list(run(name, frames))
    assert relmse(outs[-1], refs[-1]) < 0.5 * relmse(frames[-1]["color"], refs[-1])


@pytest.mark.parametrize("name", list(METHODS))
def test_bad_input_raises_value_error(name):
    if name == "oidn":
        pytest.importorskip("pyoidn")
    frame = _hostile_frame()
    frame["color"] = frame["color"].clone()
    frame["color"][0, 0, 1, 1] = float("nan")
    with pytest.raises(ValueError, match="'color' has non-finite"):
        make_method(name)(frame)
    frame = _hostile_frame()
    frame["normal"] = torch.zeros(1, 3, 8, 8)
    with pytest.raises(ValueError, match="'normal'"):
        make_method(name)(frame)


def test_temporal_reset_forgets_history(sequence):
    frames, _ = sequence(3, size=16)
    m = make_method("temporal")
    first = m(frames[0])
    m(frames[1])
    m.reset()
    assert torch.equal(m(frames[0]), first)


def test_bilateral_filters_by_the_variance_channel(scene):
    """A zero variance is the narrowest kernel (sigma_min everywhere, as gain 0 gives); the true variance of the
    synthetic noise (exponential: standard deviation = mean of the reflected light) cuts relMSE 6x (0.043 against
    0.269; 4.7-8.7x over seeds 0-4)."""
    from denoise import Bilateral

    frame, ref = scene(0, size=16)
    m = make_method("bilateral")
    none = m({**frame, "variance": torch.zeros_like(ref)})
    assert torch.equal(none, Bilateral(gain=0.0)(frame))
    reflected = torch.where(frame["mesh_id"] < 0, 0.0, ref - frame["emission"])
    told = m({**frame, "variance": reflected**2})
    assert relmse(told, ref) < 0.3 * relmse(none, ref), (relmse(told, ref), relmse(none, ref))


def test_oidn_quality_is_checked():
    with pytest.raises(ValueError, match="unknown OIDN quality"):
        OIDN(quality="best")


@pytest.mark.parametrize("quality", ["high", "fast"])
def test_oidn_reduces_relmse(scene, quality):
    pytest.importorskip("pyoidn")
    frame, ref = scene(0, size=64)
    out = make_method("oidn", quality=quality)(frame)
    assert out.shape == ref.shape and torch.isfinite(out).all()
    assert relmse(out, ref) < 0.2 * relmse(frame["color"], ref)
