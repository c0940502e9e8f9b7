from __future__ import annotations

import pytest
import torch

from denoise import SVGFParams, SVGFState, make_method, relmse, run, svgf


def test_smoke_state_shapes(scene):
    frame, _ = scene(0, size=16)
    out, state = svgf(frame)
    assert out.shape == (1, 3, 16, 16)
    assert isinstance(state, SVGFState)
    assert state.illumination.shape == (1, 3, 16, 16) and state.moments.shape == (1, 2, 16, 16)
    assert torch.all(state.history_len == 1)
    _, state = svgf(scene(1, size=16)[0], state)
    assert torch.all(state.history_len == 2)


def test_svgf_is_pure(scene):
    f0, _ = scene(0, size=16)
    f1, _ = scene(1, size=16)
    _, s0 = svgf(f0)
    a, _ = svgf(f1, s0)
    b, _ = svgf(f1, s0)  # the state is not mutated
    assert torch.equal(a, b)


@pytest.mark.parametrize("velocity", [0.0, 1.0, 0.5])
def test_svgf_beats_noisy_and_atrous_after_8_frames(sequence, velocity):
    frames, refs = sequence(8, size=64, velocity=velocity)
    out = list(run("svgf", frames))
    atrous = list(run("atrous", frames))
    e_svgf, e_atrous, e_noisy = (
        relmse(out[-1], refs[-1]),
        relmse(atrous[-1], refs[-1]),
        relmse(frames[-1]["color"], refs[-1]),
    )
    assert e_svgf < 0.05 * e_noisy
    assert e_svgf < 0.8 * e_atrous, (e_svgf, e_atrous)
    # temporal accumulation makes the error fall over the sequence
    assert e_svgf < 0.7 * relmse(out[0], refs[0])


def test_lights_are_not_blurred_into_their_surroundings(scene):
    frame, _ = scene(0, size=64)
    out, _ = svgf(frame)
    light = frame["emission"][0, 0] > 0
    torch.testing.assert_close(out[0][:, light], frame["emission"][0][:, light])
    # the ring around the light does not receive the light's radiance (5.0)
    ring = torch.nn.functional.max_pool2d(light[None, None].float(), 5, 1, 2)[0, 0].bool() & ~light
    assert out[0][:, ring].max() < 2.0


def test_no_nan_with_zero_albedo_inf_depth_and_zero_colour():
    h, w = 16, 16
    depth = torch.full((1, 1, h, w), float("inf"))
    depth[..., 8:, :] = 2.0
    frame = {
        "color": torch.zeros(1, 3, h, w),
        "albedo": torch.zeros(1, 3, h, w),
        "normal": torch.zeros(1, 3, h, w),
        "depth": depth,
        "mesh_id": torch.where(torch.isinf(depth), -1.0, 0.0),
    }
    state = None
    for _ in range(3):
        out, state = svgf(frame, state)
        assert torch.isfinite(out).all()
        assert torch.isfinite(state.illumination).all() and torch.isfinite(state.moments).all()


def test_state_of_another_size_is_a_clear_error(scene):
    _, state = svgf(scene(0, size=16)[0])
    with pytest.raises(ValueError, match="pass state=None"):
        svgf(scene(0, size=32)[0], state)


def test_bad_frame_is_a_clear_error(scene):
    frame, _ = scene(0, size=16)
    frame["color"] = frame["color"].clone()
    frame["color"][0, 1, 2, 3] = float("nan")
    with pytest.raises(ValueError, match="'color' has non-finite"):
        svgf(frame)
    frame2, _ = scene(0, size=16)
    del frame2["depth"]
    with pytest.raises(ValueError, match="depth"):
        svgf(frame2)


def test_params_are_validated_and_falcor_preset():
    with pytest.raises(ValueError, match="alpha_color"):
        SVGFParams(alpha_color=0.0)
    with pytest.raises(ValueError, match="feedback_iteration"):
        SVGFParams(iterations=2, feedback_iteration=3)
    p = SVGFParams.falcor()
    assert (p.alpha_color, p.iterations, p.sigma_l, p.alpha_moments) == (0.05, 4, 10.0, 0.2)


def test_without_motion_albedo_or_mesh_id(scene):
    frame, _ = scene(0, size=16)
    lean = {k: frame[k] for k in ("color", "depth", "normal")}
    out, state = svgf(lean)
    out, state = svgf(lean, state)
    assert torch.isfinite(out).all() and state.mesh_id is None


def test_float64_and_batch(scene):
    f64, _ = scene(0, size=16, dtype=torch.float64)
    out, _ = svgf(f64)
    assert out.dtype == torch.float64
    f, _ = scene(0, size=16)
    g, _ = scene(0, size=16, seed=5)
    both = {k: torch.cat([f[k], g[k]]) for k in f}
    out2, _ = svgf(both)
    torch.testing.assert_close(out2[:1], svgf(f)[0])


def test_module_matches_functional(sequence):
    frames, _ = sequence(3, size=16, velocity=1.0)
    m = make_method("svgf")
    state = None
    for f in frames:
        a = m(f)
        b, state = svgf(f, state)
        assert torch.equal(a, b)
