"""The evaluation script: metrics per method and frame, the report files, EXR folders and scenes as input."""

import json
import math

import pytest
import torch

from denoise.evaluate import evaluate, load_exr_sequence, main
from denoise.report import write_report


def test_every_method_is_scored_per_frame_and_svgf_beats_the_input(sequence):
    frames, refs = sequence(10, velocity=1.0)
    results = evaluate(frames, refs, ["noisy", "temporal", "atrous", "svgf"], warmup=6, progress=False)
    by = {r.name: r for r in results}
    assert [r.name for r in results] == ["noisy", "temporal", "atrous", "svgf"]
    for r in results:
        assert len(r.per_frame["relmse"]) == len(r.per_frame["ssim"]) == len(r.seconds) == 10
        assert {"all", "after_warmup"} <= set(r.temporal)
    assert by["svgf"].mean("relmse", 6) < 0.5 * by["noisy"].mean("relmse", 6)
    assert by["svgf"].mean("relmse", 6) < by["atrous"].mean("relmse", 6)
    assert by["svgf"].temporal["after_warmup"] < by["noisy"].temporal["after_warmup"]


def test_bad_input_is_named(sequence):
    frames, refs = sequence(3)
    with pytest.raises(ValueError, match="unknown denoising method 'nlm'"):
        evaluate(frames, refs, ["nlm"], progress=False)
    with pytest.raises(ValueError, match="one reference per frame"):
        evaluate(frames, refs[:2], ["noisy"], progress=False)
    bad = dict(frames[1])
    bad["color"] = bad["color"].clone()
    bad["color"][0, 0, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="color"):
        evaluate([frames[0], bad, frames[2]], refs, ["noisy"], progress=False)


def test_report_and_exr_folder_round_trip(sequence, tmp_path, capsys):
    from torchrt.io import write_exr

    frames, refs = sequence(4, velocity=1.0)
    src = tmp_path / "frames"
    (src / "reference").mkdir(parents=True)
    for i, (f, r) in enumerate(zip(frames, refs, strict=True)):
        write_exr(src / f"frame_{i:04d}.exr", {k: v for k, v in f.items() if k != "position"})
        write_exr(src / "reference" / f"frame_{i:04d}.exr", {"color": r})
    loaded, loaded_refs = load_exr_sequence(src)
    assert len(loaded) == 4 and torch.equal(loaded_refs[2], refs[2].float())
    out = tmp_path / "report"
    assert main(["--exr-dir", str(src), "--methods", "noisy,svgf", "--warmup", "2", "--out", str(out)]) == 0
    assert "| svgf |" in capsys.readouterr().out
    for name in ("report.md", "results.json", "metrics.png", "crops.png"):
        assert (out / name).is_file(), name
    data = json.loads((out / "results.json").read_text())
    assert set(data["methods"]) == {"noisy", "svgf"} and len(data["methods"]["svgf"]["per_frame"]["relmse"]) == 4
    assert main(["--exr-dir", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert main(["--exr-dir", str(src), "--methods", "noisy,median", "--out", str(out)]) == 2
    assert "available: noisy" in capsys.readouterr().err


def test_report_of_results_alone(sequence, tmp_path):
    frames, refs = sequence(3)
    results = evaluate(frames, refs, ["noisy", "bilateral"], warmup=1, progress=False)
    report = write_report(tmp_path, results, frames, refs, 1, {"source": "synthetic"})
    text = report.read_text()
    assert "| bilateral |" in text and "relMSE per frame" in text


def test_a_scene_is_rendered_with_references_and_cached(tmp_path):
    out = tmp_path / "eval"
    args = ["--scene", "scenes/animated_room.json", "--frames", "3", "--resolution", "16x12", "--reference-spp", "4",
            "--max-depth", "2", "--methods", "noisy,temporal", "--warmup", "1", "--out", str(out),
            "--cache-dir", str(tmp_path / "cache")]  # fmt: skip
    assert main(args) == 0
    cached = sorted((tmp_path / "cache").rglob("frame_*.exr"))
    assert len(cached) == 9  # three frames and the two half references of each
    assert main(args) == 0  # the second run reads them back
    assert sorted((tmp_path / "cache").rglob("frame_*.exr")) == cached


def test_seeds_halves_lag_images_and_parameters(tmp_path):
    """Two seeds share references; the noise-free temporal metric, the lag on the moving ball, every output file."""
    out = tmp_path / "eval"
    args = ["--scene", "scenes/animated_room.json", "--frames", "4", "--resolution", "24x18", "--reference-spp", "8",
            "--max-depth", "2", "--methods", "noisy,svgf,asvgf", "--warmup", "1", "--seeds", "0,1",
            "--out", str(out), "--cache-dir", str(tmp_path / "cache")]  # fmt: skip
    assert main(args) == 0
    data = json.loads((out / "results.json").read_text())
    summary = data["summary"]
    assert set(summary) == {"noisy", "svgf", "asvgf"}
    for name, stats in summary.items():
        # mean and sample standard deviation over the two seeds of the after-warm-up means
        a, b = (sum(r[1:]) / len(r[1:]) for r in (seed[name]["per_frame"]["relmse"] for seed in data["per_seed"]))
        assert math.isfinite(a) and math.isfinite(b) and a != b  # two noise realisations
        assert stats["relmse"]["mean"] == pytest.approx((a + b) / 2)
        assert stats["relmse"]["std"] == pytest.approx(abs(a - b) / math.sqrt(2))
        assert {"temporal", "temporal_rms", "lag", "seconds"} <= set(stats)
    # the two 4-spp reference halves flicker less than the 1-spp frames (measured 0.041 against 0.066)
    assert 0 < data["reference_temporal_noise"] < 0.8 * summary["noisy"]["temporal"]["mean"]
    assert len(data["per_seed"]) == 2
    assert data["methods"]["asvgf"]["params"]["params.reject_gradients"] is True
    for name in ("report.md", "metrics.png", "crops.png"):
        assert (out / name).is_file(), name
    assert len(list((out / "images" / "svgf").glob("frame_*.exr"))) == 4
    assert len(list((out / "images" / "svgf").glob("frame_*.png"))) == 4
    text = (out / "report.md").read_text()
    assert "moving ball" in text and "## Parameters" in text and "+-" in text
    refs = sorted(p.name for p in (tmp_path / "cache").iterdir() if "seed" not in p.name)
    assert len(refs) == 2  # the two reference halves, shared by both seeds


def test_missing_optional_dependencies_are_refused_before_rendering(tmp_path, monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "pyoidn", None)
    args = ["--scene", "scenes/animated_room.json", "--frames", "2", "--methods", "noisy,temporal_oidn",
            "--out", str(tmp_path / "o"), "--cache-dir", str(tmp_path / "cache")]  # fmt: skip
    assert main(args) == 2
    assert "temporal_oidn need Intel Open Image Denoise" in capsys.readouterr().err
    assert not (tmp_path / "cache").exists()  # nothing was rendered


def test_exr_folders_of_other_renderers(sequence, tmp_path):
    """pbrt-v4's layer names (Albedo, Ns, P) and Mitsuba's (sh_normal) read as torchrt's; no motion warns."""
    from torchrt.io import write_exr

    frames, refs = sequence(3)
    src = tmp_path / "pbrt"
    (src / "reference").mkdir(parents=True)
    for i, (f, r) in enumerate(zip(frames, refs, strict=True)):
        position = torch.cat([torch.zeros_like(f["depth"]), torch.zeros_like(f["depth"]), -f["depth"]], 1)
        write_exr(src / f"frame_{i:04d}.exr", {"color": f["color"], "Albedo": f["albedo"], "Ns": f["normal"],
                                               "P": position})  # fmt: skip
        write_exr(src / "reference" / f"frame_{i:04d}.exr", {"color": r})
    with pytest.warns(UserWarning, match="without a 'motion' layer"):
        loaded, _ = load_exr_sequence(src)
    assert {"albedo", "normal", "depth"} <= set(loaded[0])
    torch.testing.assert_close(loaded[1]["depth"], frames[1]["depth"].float())
    torch.testing.assert_close(loaded[1]["normal"], frames[1]["normal"].float())
