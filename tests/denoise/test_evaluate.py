"""The evaluation script: metrics per method and frame, the report files, EXR folders and scenes as input."""

import json

import pytest
import torch

from denoise.evaluate import evaluate, load_exr_sequence, main, write_report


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
    assert len(cached) == 6  # three frames and three references
    assert main(args) == 0  # the second run reads them back
    assert sorted((tmp_path / "cache").rglob("frame_*.exr")) == cached
