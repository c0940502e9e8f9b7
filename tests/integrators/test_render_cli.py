from __future__ import annotations

import warnings
import zlib
from pathlib import Path

import pytest
import torch

from torchrt.channels import RenderOutput
from torchrt.cli import main
from torchrt.io.png import write_png
from torchrt.rendering import render
from torchrt.scene.demo import demo_scene


@pytest.fixture(scope="module")
def small_render():
    scene = demo_scene(48, 32)
    return scene, render(scene, spp=2, seed=3, integrator="eyelight")


def test_render_channels_and_contract(small_render):
    _, out = small_render
    assert set(out) == {
        "color", "albedo", "normal", "depth", "position", "mesh_id", "emission", "spp", "variance", "relative_variance",
        "motion", "moments", "nonfinite",
    }
    for name, t in out.items():
        assert t.dtype == torch.float32 and t.shape[0] == 1 and t.shape[2:] == (32, 48), name
    assert bool(torch.isfinite(out["color"]).all())
    assert float(out["motion"].abs().max()) < 1e-3  # a still scene: nothing moves between frames
    hit = out["mesh_id"][0, 0] >= 0
    assert 0.5 < float(hit.float().mean()) < 1.0  # the sky is visible above the ground
    assert bool(torch.isinf(out["depth"][0, 0][~hit]).all())
    assert bool((out["depth"][0, 0][hit] > 0).all())
    n = out["normal"][0].permute(1, 2, 0)[hit]
    assert float((n.norm(dim=1) - 1).abs().max()) < 1e-5  # renormalised average of 2 jittered samples
    # The key light casts shadows: some lit ground pixels are darker than the rest of the ground.
    ground = out["mesh_id"][0, 0] == 0
    lum = out["color"][0].mean(0)[ground]
    assert float(lum.min()) < 0.5 * float(lum.max())


def test_render_is_deterministic_and_seeded(small_render):
    scene, out = small_render
    again = render(scene, spp=2, seed=3, integrator="eyelight")
    assert torch.equal(out["color"], again["color"])
    other = render(scene, spp=2, seed=4, integrator="eyelight")["color"]
    # another seed is other noise around the same image: pixels move by 5% on average (seeds 4-7: 4.7-5.2%), the
    # image mean by 0.6% (0.4-0.7%)
    mean = float(out["color"].mean())
    assert 0.02 < float((other - out["color"]).abs().mean()) / mean < 0.1
    assert abs(float(other.mean()) / mean - 1) < 0.02


def test_render_errors(small_render):
    scene, _ = small_render
    with pytest.raises(ValueError, match="available: path, direct, eyelight, ao"):
        render(scene, integrator="nope")
    with pytest.raises(ValueError, match="available: independent, stratified, halton, sobol, pmj02, zsobol"):
        render(scene, sampler="sobolx")
    with pytest.raises(ValueError, match="spp"):
        render(scene, spp=0)
    with pytest.raises(ValueError, match="unknown channel"):
        RenderOutput({"colour": torch.zeros(1, 3, 2, 2)})


def test_png_roundtrip_header(tmp_path):
    img = torch.zeros(1, 3, 4, 5)
    img[0, 0, 1, 2] = 1.0
    img[0, 1, 0, 0] = float("nan")  # NaN must not reach the file as garbage: it maps to 0
    path = write_png(tmp_path / "a" / "x.png", img)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    idat = data.index(b"IDAT")
    size = int.from_bytes(data[idat - 4 : idat], "big")
    raw = zlib.decompress(data[idat + 4 : idat + 4 + size])
    rows = [raw[r * 16 + 1 : (r + 1) * 16] for r in range(4)]
    assert rows[1][6:9] == bytes([255, 0, 0])
    assert rows[0][0:3] == bytes([0, 0, 0])
    with pytest.raises(ValueError, match="C = 1 or 3"):
        write_png(tmp_path / "y.png", torch.zeros(1, 2, 4, 4))


def test_cli_render_and_errors(tmp_path, capsys):
    out = tmp_path / "demo.png"
    assert main(["render", "demo", "--spp", "1", "--resolution", "24x16", "--png", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert main(["render", str(tmp_path / "scene.yaml")]) == 2
    assert "scene.yaml: not a scene torchrt can load" in capsys.readouterr().err
    assert main(["render", str(tmp_path / "scene.json")]) == 2
    assert "scene.json: scene file not found" in capsys.readouterr().err
    assert main(["render", str(tmp_path / "missing.obj")]) == 2
    assert "missing.obj: mesh file not found" in capsys.readouterr().err
    assert main(["render", "demo", "-o", str(tmp_path / "x.tif")]) == 2
    assert "output must be .exr or .png" in capsys.readouterr().err
    assert main(["render", "demo", "--resolution", "12by8"]) == 2
    assert "expected WIDTHxHEIGHT" in capsys.readouterr().err
    assert main(["info", "demo"]) == 0
    assert "BVH:" in capsys.readouterr().out


def test_cli_scene_file_with_overrides(tmp_path, capsys):
    import subprocess
    import sys
    from pathlib import Path

    cornell = Path(__file__).resolve().parents[2] / "scenes" / "cornell_box.json"
    png = tmp_path / "c.png"
    cmd = [sys.executable, "-m", "torchrt.cli", "render", str(cornell), "--resolution", "24x16", "--spp", "1",
           "--set", "camera.fov=30", "--png", str(png)]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    assert "24x16, 1 spp, path, independent sampler, rays: native" in done.stdout and str(png) in done.stdout
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert main(["info", str(cornell)]) == 0
    info = capsys.readouterr().out
    assert "left wall (red): material diffuse" in info and "emits [17.0, 12.0, 4.0]" in info
    exr = tmp_path / "c.exr"
    assert main(["render", str(cornell), "--resolution", "8x6", "--spp", "2", "-o", str(exr)]) == 0
    from torchrt.io.exr import read_exr, read_exr_metadata

    channels = read_exr(exr)
    assert {"color", "albedo", "normal", "depth", "mesh_id", "emission", "spp"} <= set(channels)
    assert channels["color"].shape == (1, 3, 6, 8)
    meta = read_exr_metadata(exr)
    assert meta["spp"] == 2 and meta["integrator"] == "path" and meta["scene"] == str(cornell)
    capsys.readouterr()
    assert main(["render", str(cornell), "--set", "render.spp=0"]) == 2
    assert "render.spp: expected an integer >= 1" in capsys.readouterr().err


def test_render_independent_of_batch_size():
    scene = demo_scene(20, 14)
    a = render(scene, spp=5, sampler="sobol", seed=2, batch_lanes=20 * 14 * 5)
    b = render(scene, spp=5, sampler="sobol", seed=2, batch_lanes=20 * 14 * 2)
    c = render(scene, spp=5, sampler="sobol", seed=2, batch_lanes=1)
    for name in a:
        torch.testing.assert_close(a[name], b[name], rtol=1e-6, atol=1e-7)
        torch.testing.assert_close(a[name], c[name], rtol=1e-6, atol=1e-7)


def test_cli_accel_choice_is_reported_and_gives_the_same_image(tmp_path, capsys, monkeypatch):
    from torchrt.io import read_exr

    monkeypatch.setenv("TORCHRT_ACCEL", "auto")  # restored afterwards: --accel sets it for the process
    assert main(["info", "cornell_box", "--accel", "tensor"]) == 0
    assert "rays: tensor traversal" in capsys.readouterr().out
    assert main(["info", "cornell_box"]) == 0
    assert "rays: native kernel, BVH8" in capsys.readouterr().out
    images = {}
    for accel, shading in (("native", "tensor"), ("tensor", "auto"), ("native", "auto")):
        out = tmp_path / f"{accel}-{shading}.exr"
        args = ["render", "cornell_box", "--resolution", "16x12", "--spp", "2", "--accel", accel, "--shading", shading,
                "-o", str(out)]  # fmt: skip
        assert main(args) == 0
        ran = "fused" if (accel, shading) == ("native", "auto") else "tensor"
        assert f"rays: {accel}, shading: {ran}" in capsys.readouterr().out
        images[accel, ran] = read_exr(out)
    # the two accelerators answer every query with the same bits, so the same shading gives the same image
    for name, value in images["native", "tensor"].items():
        assert torch.equal(value, images["tensor", "tensor"][name]), name
    # the fused native shading computes the same estimator in float32 with its own rounding
    for name, value in images["native", "fused"].items():
        torch.testing.assert_close(value, images["tensor", "tensor"][name], rtol=1e-4, atol=1e-5, msg=name)


def _scene_with_sampler(tmp_path, sampler):
    import json

    desc = json.loads((Path(__file__).parents[2] / "scenes" / "cornell_box.json").read_text())
    desc.setdefault("render", {}).pop("sampler", None)
    if sampler is not None:
        desc["render"]["sampler"] = sampler
    path = tmp_path / f"cornell_{sampler}.json"
    path.write_text(json.dumps(desc))
    return path


def test_the_scene_names_the_sampler_else_sobol(tmp_path):
    from torchrt.scene import load_scene

    silent = load_scene(_scene_with_sampler(tmp_path, None), resolution=[8, 6])
    named = load_scene(_scene_with_sampler(tmp_path, "pmj02"), resolution=[8, 6])
    for scene, want, other in ((silent, "sobol", "pmj02"), (named, "pmj02", "sobol")):
        got = render(scene, spp=2, max_depth=3)["color"]
        assert torch.equal(got, render(scene, spp=2, max_depth=3, sampler=want)["color"])
        assert not torch.equal(got, render(scene, spp=2, max_depth=3, sampler=other)["color"])


def test_mitsuba_sampler_names_map_with_a_note(tmp_path):
    from torchrt.scene import load_scene

    path = _scene_with_sampler(tmp_path, "multijitter")
    note = r"cornell_multijitter\.json: render\.sampler: Mitsuba's 'multijitter'.*'pmj02'"
    with pytest.warns(UserWarning, match=note):
        scene = load_scene(path, resolution=[8, 6])
    assert scene.render_options["sampler"] == "pmj02"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_scene(_scene_with_sampler(tmp_path, "stratified")).render_options["sampler"] == "stratified"


def test_cli_renders_with_the_scene_sampler(tmp_path, capsys):
    path = _scene_with_sampler(tmp_path, "pmj02")
    exr = tmp_path / "c.exr"
    assert main(["render", str(path), "--spp", "1", "--resolution", "8x6", "-o", str(exr)]) == 0
    from torchrt.io.exr import read_exr_metadata

    assert "path, pmj02 sampler" in capsys.readouterr().out
    assert read_exr_metadata(exr)["sampler"] == "pmj02"


def test_demo_is_a_lit_path_traced_scene():
    scene = demo_scene(32, 24)
    assert scene.render_options["integrator"] == "path" and scene.render_options["spp"] == 16
    out = render(scene, spp=2)
    color = out["color"][0]
    assert bool(torch.isfinite(color).all())
    ground = out["mesh_id"][0, 0] == 0
    assert float(color.mean(0)[ground].mean()) > 0.05  # lit by the area light and the sky
    sky = out["mesh_id"][0, 0] < 0
    sky_color = color[:, sky].median(1).values  # the constant sky (edge pixels average in some geometry)
    torch.testing.assert_close(sky_color, torch.tensor([0.25, 0.3, 0.4]), rtol=1e-5, atol=1e-6)


TINY = ["--spp", "1", "--resolution", "8x6", "-q"]


def test_a_render_without_output_writes_scene_name_exr_here(tmp_path, monkeypatch, capsys):
    from torchrt import __version__
    from torchrt.io.exr import read_exr, read_exr_metadata

    monkeypatch.chdir(tmp_path)
    assert main(["render", "demo", *TINY, "--max-depth", "3", "--rr-depth", "2"]) == 0
    assert capsys.readouterr().out == ""  # --quiet: no summary line
    channels, meta = read_exr(tmp_path / "demo.exr"), read_exr_metadata(tmp_path / "demo.exr")
    assert channels["color"].shape == (1, 3, 6, 8)
    assert meta["max_depth"] == 3 and meta["rr_depth"] == 2 and meta["light_sampler"] == "power"
    assert meta["strategy"] == "mis" and meta["clamp"] == "none" and meta["torchrt_version"] == __version__
    cornell = Path(__file__).resolve().parents[2] / "scenes" / "cornell_box.json"
    assert main(["render", str(cornell), *TINY, "--clamp", "2.5", "--integrator", "direct"]) == 0
    meta = read_exr_metadata(tmp_path / "cornell_box.exr")
    assert meta["max_depth"] == 2 and meta["clamp"] == 2.5 and meta["integrator"] == "direct"
    assert main(["render", "demo", *TINY, "--png", "p.png"]) == 0  # a preview only: no EXR besides
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cornell_box.exr", "demo.exr", "p.png"]


def _no_render(*args, **kwargs):
    raise AssertionError("the render started before the options were checked")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--png", "x.jpg"], "--png x.jpg: the preview must be a .png"),
        (["-o", "x.tif"], "output must be .exr or .png"),
        (["--exposure", "nan"], "--exposure nan: expected a finite number"),
        (["--spp", "0"], "--spp 0: expected an integer >= 1"),
        (["--threads", "0"], "--threads 0: expected an integer >= 1"),
        (["--rr-depth", "0"], "--rr-depth 0: expected an integer >= 1"),
        (["--max-depth", "0"], "--max-depth 0: expected an integer >= 1, or -1"),
        (["--clamp", "-1"], "--clamp -1.0: expected a finite number > 0"),
        (["--target", "inf"], "--target inf: expected a finite number > 0"),
        (["--resolution", "0x8"], "width and height must be in 1..65536"),
        (["--resolution", "100000x8"], "width and height must be in 1..65536"),
        (["--set", "=3"], "expected key.path=value"),
        (["--frames", "a:b", "-o", "d"], "expected A:B, A: or N"),
        (["--integrator", "ao", "--max-depth", "3"], "--max-depth: the 'ao' integrator has no such option"),
        (["--integrator", "direct", "--rr-depth", "3"], "--rr-depth: the 'direct' integrator has no such option"),
        (["--ray-address", "1.2.3.4:1"], "--ray-address needs --backend ray"),
    ],
)
def test_every_option_is_checked_before_the_scene_is_loaded(argv, message, monkeypatch, capsys):
    import torchrt.cli as cli
    import torchrt.rendering

    monkeypatch.setattr(cli, "_load", _no_render)
    monkeypatch.setattr(torchrt.rendering, "render", _no_render)
    assert main(["render", "demo", *argv]) == 2
    assert message in capsys.readouterr().err


def test_an_unknown_png_channel_is_a_usage_error_before_rendering(monkeypatch, capsys):
    import torchrt.cli as cli

    monkeypatch.setattr(cli, "_load", _no_render)
    with pytest.raises(SystemExit) as stop:
        main(["render", "demo", "--png", "x.png", "--png-channel", "colour"])
    assert stop.value.code == 2 and "invalid choice: 'colour'" in capsys.readouterr().err


def test_the_scene_integrator_is_checked_against_the_flags_before_the_render(monkeypatch, capsys):
    import torchrt.rendering

    monkeypatch.setattr(torchrt.rendering, "render", _no_render)
    assert main(["render", "ao_bunny", "--max-depth", "3"]) == 2  # ao_bunny's file asks for the ao integrator
    assert "--max-depth: the 'ao' integrator has no such option" in capsys.readouterr().err


def test_exposure_brightens_a_png_output(tmp_path):
    from PIL import Image

    means = []
    for ev in ("0", "2"):
        png = tmp_path / f"ev{ev}.png"
        assert main(["render", "demo", *TINY, "--integrator", "eyelight", "-o", str(png), "--exposure", ev]) == 0
        import numpy as np

        means.append(float(np.asarray(Image.open(png).convert("RGB"), dtype=np.float64).mean()))
    assert means[1] > 1.3 * means[0]


def test_non_finite_pixels_are_reported_and_written_as_zero(tmp_path, monkeypatch, capsys):
    import torchrt.rendering
    from torchrt.io.exr import read_exr, read_exr_metadata

    real = torchrt.rendering.render

    def nan_render(*args, **kwargs):
        out = real(*args, **kwargs)
        color = out["color"].clone()
        color[0, 1, 2, 3] = float("nan")
        color[0, :, 0, 0] = float("inf")
        return RenderOutput({**dict(out.items()), "color": color})

    monkeypatch.setattr(torchrt.rendering, "render", nan_render)
    exr = tmp_path / "x.exr"
    assert main(["render", "demo", *TINY, "-o", str(exr), "--png", str(tmp_path / "x.png")]) == 0
    err = capsys.readouterr().err
    assert "non-finite values (NaN or inf) in 2 of 48 pixels (color 2); written as 0" in err
    color = read_exr(exr)["color"]
    assert bool(torch.isfinite(color).all()) and float(color[0, 1, 2, 3]) == 0 and float(color[0, :, 0, 0].sum()) == 0
    assert read_exr_metadata(exr)["nonfinite_pixels"] == 2
    assert (tmp_path / "x.png").is_file()


def test_replace_non_finite_keeps_the_contract_infinities():
    from torchrt.cli import replace_non_finite

    depth = torch.tensor([[[[1.0, float("inf"), float("nan")]]]])
    position = torch.tensor([[[[0.0, float("inf"), 0.0]]] * 3])
    fixed, bad = replace_non_finite({"depth": depth, "position": position})
    assert bad == {"depth": 1}  # +inf depth and the position behind it mean "nothing hit"
    assert fixed["depth"][0, 0, 0].tolist() == [1.0, float("inf"), 0.0]


def test_hide_emitters_threads_and_adaptive_spp_reach_the_render(tmp_path, capsys):
    from torchrt.io.exr import read_exr, read_exr_metadata

    before = torch.get_num_threads()
    try:
        shown, hidden = tmp_path / "shown.exr", tmp_path / "hidden.exr"
        assert main(["render", "demo", *TINY, "-o", str(shown), "--threads", "1"]) == 0
        assert torch.get_num_threads() == 1
        assert main(["render", "demo", *TINY, "-o", str(hidden), "--hide-emitters"]) == 0
    finally:
        torch.set_num_threads(before)
    sky = read_exr(shown)["mesh_id"][0, 0] < 0
    assert float(read_exr(shown)["color"][0][:, sky].min()) > 0.2  # the constant sky
    assert float(read_exr(hidden)["color"][0][:, sky].abs().max()) == 0
    assert read_exr_metadata(hidden)["hide_emitters"] == "True"
    adaptive = tmp_path / "adaptive.exr"
    assert main(["render", "demo", "--resolution", "8x6", "-o", str(adaptive), "--adaptive", "quality",
                 "--max-spp", "8", "--target", "1e-9"]) == 0  # fmt: skip
    assert "spp (adaptive, mean)" in capsys.readouterr().out
    meta = read_exr_metadata(adaptive)
    assert meta["adaptive"] == "quality" and meta["spp_max"] == 8 and 4 <= meta["spp_mean"] <= 8


def test_version_and_help_lists_come_from_the_registries(capsys):
    import argparse

    from torchrt import __version__
    from torchrt.cli import build_parser
    from torchrt.integrators import integrator_names
    from torchrt.rendering import SAMPLERS
    from torchrt.study.registry import LESSONS

    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out.strip() == f"torchrt {__version__}"
    parser = build_parser()
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    for name, sub in subs.items():
        for action in sub._actions:
            assert action.help, f"torchrt {name} {action.option_strings or action.dest} has no help"
    render_help, study_help = subs["render"].format_help(), subs["study"].format_help()
    assert all(n in render_help for n in (*integrator_names(), *SAMPLERS))
    assert "NaN or infinite are counted" in " ".join(render_help.split())
    assert all(f"{lesson}," in study_help or f"{lesson})" in study_help for lesson in LESSONS)
    assert "about 3 minutes" in study_help


def test_a_film_that_cannot_fit_is_refused_before_allocating(capsys):
    from torchrt.rendering.render import FILM_BYTES_PER_PIXEL, check_film_fits
    from torchrt.scene.loader import load_scene

    huge = {"camera": {"type": "perspective", "resolution": [65536, 65536]}, "shapes": [{"type": "sphere"}]}
    scene = load_scene(huge)
    with pytest.raises(ValueError, match=r"a 65536x65536 render needs about 8192 GiB for its film"):
        render(scene, spp=1)
    check_film_fits(100, 100, "cpu", available=100 * 100 * FILM_BYTES_PER_PIXEL)  # exactly fits
    with pytest.raises(ValueError, match="needs about"):
        check_film_fits(100, 101, "cpu", available=100 * 100 * FILM_BYTES_PER_PIXEL)
    assert main(["render", "demo", "--resolution", "65536x65536", "-q"]) == 2
    assert "render needs about" in capsys.readouterr().err
