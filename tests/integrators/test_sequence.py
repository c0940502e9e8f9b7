"""render_sequence and `torchrt render --frames`: G-buffers with motion per frame, cached references."""

import pytest
import torch

import torchrt
from torchrt.channels import RenderOutput
from torchrt.cli import main
from torchrt.execution.sequence import REFERENCE_SEED_OFFSET, irradiance

SCENE = "scenes/animated_room.json"
SMALL = {"resolution": [24, 16]}


def test_frames_have_the_hybrid_pipelines_channels_and_cached_references(tmp_path):
    seq = torchrt.render_sequence(SCENE, [3, 4], spp=1, reference_spp=4, cache_dir=tmp_path, overrides=SMALL,
                                  max_depth=2, progress=False)  # fmt: skip
    assert seq.frames == [3, 4] and len(seq.outputs) == 2 and len(seq.references) == 2
    for name in ("color", "albedo", "normal", "depth", "position", "mesh_id", "emission", "motion"):
        assert name in seq.outputs[0], name
    assert seq.channel("motion").shape == (2, 2, 16, 24)
    direct = torchrt.render(torchrt.load_scene(SCENE, frame=4, **SMALL), spp=1, frame=4, max_depth=2)
    assert torch.equal(direct["color"], seq.outputs[1]["color"])  # a frame is the plain render of that frame
    assert torch.equal(direct["motion"], seq.outputs[1]["motion"]) and float(direct["motion"].abs().max()) > 0.1
    # a reference is the render of its frame at reference_spp with the references' own seed
    ref = torchrt.render(torchrt.load_scene(SCENE, frame=3, **SMALL), spp=4, frame=3, max_depth=2,
                         seed=REFERENCE_SEED_OFFSET)  # fmt: skip
    assert torch.equal(seq.references[0], ref["color"])
    files = sorted(tmp_path.rglob("frame_*.exr"))
    assert len(files) == 2
    again = torchrt.render_sequence(SCENE, [3, 4], spp=1, reference_spp=4, cache_dir=tmp_path, overrides=SMALL,
                                    max_depth=2, progress=False)  # fmt: skip
    assert all(torch.equal(a, b) for a, b in zip(seq.references, again.references, strict=True))
    assert sorted(tmp_path.rglob("frame_*.exr")) == files


def test_irradiance_divides_by_albedo_only_where_it_is_not_black():
    out = RenderOutput({
        "color": torch.tensor([2.0, 1.0, 0.5, 0.3]).reshape(1, 1, 1, 4).expand(1, 3, 1, 4),
        "albedo": torch.tensor([0.5, 0.0, 1.0, 0.0]).reshape(1, 1, 1, 4).expand(1, 3, 1, 4),
        "emission": torch.tensor([0.0, 0.0, 0.0, 0.3]).reshape(1, 1, 1, 4).expand(1, 3, 1, 4),
    })  # fmt: skip
    e = irradiance(out)[0, 0, 0].tolist()
    assert e == pytest.approx([4.0, 1.0, 0.5, 0.0])


def test_sequence_errors_name_the_problem():
    with pytest.raises(ValueError, match=r"outside the animation's 32 frames"):
        torchrt.render_sequence(SCENE, [40], overrides=SMALL, progress=False)


def test_cli_frames_writes_one_exr_per_frame(tmp_path, capsys):
    out = tmp_path / "frames"
    assert main(["render", SCENE, "--frames", "1:3", "--spp", "1", "--resolution", "16x12", "--max-depth", "2",
                 "-o", str(out)]) == 0  # fmt: skip
    assert sorted(p.name for p in out.glob("*.exr")) == ["frame_0001.exr", "frame_0002.exr"]
    frame = torchrt.io.read_exr(out / "frame_0002.exr")
    assert "motion" in frame and frame["motion"].shape == (1, 2, 12, 16)
    assert main(["render", SCENE, "--frames", "0:99", "-o", str(out)]) == 2
    assert "has frames [0, 32)" in capsys.readouterr().err
    assert main(["render", SCENE, "--frames", "0:1", "-o", str(tmp_path / "x.exr")]) == 2
    assert main(["render", SCENE, "--frames", "0:1", "-o", str(out), "--ray-address", "1.2.3.4:6379"]) == 2


def test_cli_frames_take_a_builtin_scene_name(tmp_path, capsys):
    out = tmp_path / "frames"
    assert main(["render", "animated_room", "--frames", "4", "--spp", "1", "--resolution", "8x6", "--max-depth", "2",
                 "-o", str(out), "-q"]) == 0  # fmt: skip
    assert [p.name for p in out.glob("*.exr")] == ["frame_0004.exr"]
    assert capsys.readouterr().out == ""
    assert main(["render", "demo", "--frames", "0:1", "-o", str(out)]) == 2
    assert "--frames needs a scene file" in capsys.readouterr().err
