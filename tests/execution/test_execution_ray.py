"""On a real local Ray cluster (loopback, 2 worker CPUs): split renders, a killed worker, a failing unit, a grid."""

import os
import sys
from pathlib import Path

import pytest
import torch

import torchrt
from torchrt.execution import (
    RayBackend,
    RenderUnit,
    UnitError,
    frame_path,
    render_block,
    render_frames,
    render_passes,
    split_samples,
)
from torchrt.rendering import merge_samples

ray = pytest.importorskip("ray")
pytestmark = pytest.mark.ray

ROOT = Path(__file__).resolve().parents[2]
CORNELL = ROOT / "scenes" / "cornell_box.json"
ROOM = ROOT / "scenes" / "animated_room.json"
KW = {"seed": 5, "max_depth": 4}
SPP = 8


@pytest.fixture(scope="module")
def backend():
    # The workers cannot import this test module: ship its functions by value.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    with pytest.MonkeyPatch.context() as mp:
        mp.delenv("RAY_ADDRESS", raising=False)  # a private local cluster, whatever the environment says
        be = RayBackend(num_workers=2, max_retries=3)
        be.connect()
    yield be
    be.close()
    ray.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert not ray.is_initialized()


@pytest.fixture(scope="module")
def scene():
    return torchrt.load_scene(CORNELL, resolution=[24, 16]).build()


@pytest.fixture(scope="module")
def reference(scene):
    return torchrt.render(scene, spp=SPP, **KW)


def assert_same(a, b):
    assert set(a) == set(b)
    for name in a:
        assert torch.equal(a[name], b[name]), name


def test_cluster_is_local_and_loopback(backend):
    assert ray.cluster_resources().get("CPU") == 2
    assert {n["NodeManagerAddress"] for n in ray.nodes()} == {"127.0.0.1"}


def test_four_passes_equal_one_render(backend, scene, reference):
    out = render_passes(scene, SPP, 4, backend=backend, progress=False, **KW)
    assert_same(reference, out)


def test_frames_load_in_the_workers_and_equal_local_renders(backend, tmp_path):
    res = {"resolution": [16, 12]}
    outs = render_frames(ROOM, [0, 3], 1, backend=backend, out_dir=tmp_path, overrides=res, progress=False)
    assert frame_path(tmp_path, 3).is_file()
    assert_same(outs[1], torchrt.render(torchrt.load_scene(ROOM, frame=3, **res), spp=1, frame=3))


def _units(scene):
    return [RenderUnit(scene.source, 0, a, b, SPP, dict(KW)) for a, b in split_samples(SPP, 4)]


def _dies_once(marker):
    def block(scene, unit):
        if unit.start == 2 and not os.path.exists(marker):
            Path(marker).touch()  # the retry finds it and renders
            os._exit(1)  # the worker process dies mid-run
        return (os.getpid(), render_block(scene, unit))

    return block


def test_a_killed_worker_is_retried_and_the_image_is_the_same(backend, scene, reference, tmp_path):
    marker = tmp_path / "died"
    got = backend.map(_dies_once(str(marker)), _units(scene), shared=scene, progress=False)
    assert marker.exists()
    assert_same(reference, merge_samples(scene, [b for _, b in got], spp=SPP, **KW))


def _fails_on_third(scene, unit):
    if unit.start == 4:
        raise ArithmeticError(f"samples {unit.start}-{unit.stop} overflowed")
    return render_block(scene, unit)


def test_a_failing_unit_is_named_and_the_others_are_cached(backend, scene, tmp_path):
    units = _units(scene)
    with pytest.raises(UnitError) as e:
        backend.map(_fails_on_third, units, shared=scene, progress=False, cache_dir=tmp_path)
    msg = str(e.value)
    assert "unit 2 RenderUnit(" in msg and "start=4, stop=6" in msg
    assert "ArithmeticError: samples 4-6 overflowed" in msg
    assert "3 of 4 units finished" in msg
    assert sorted(e.value.completed) == [0, 1, 3]
    assert len(list(tmp_path.glob("frame0000_s*.pt"))) == 3


def _cell(shared, item):
    a, b = item
    return shared["scale"] * a + b, os.getpid()


def test_generic_map_over_a_grid(backend):
    grid = [(a, b) for a in range(3) for b in range(4)]
    done = []
    got = backend.map(_cell, grid, shared={"scale": 10}, progress=False, on_result=lambda i, r: done.append(i))
    assert [v for v, _ in got] == [10 * a + b for a, b in grid]
    assert sorted(done) == list(range(len(grid)))
    assert all(pid != os.getpid() for _, pid in got)  # ran in the workers


def test_evaluation_cells_run_on_ray_equal_local(backend):
    """The evaluation grid's cells (one denoising method over a sequence each) give the local numbers."""
    from denoise.evaluate import _run_methods

    g = torch.Generator().manual_seed(0)
    ref = torch.rand(1, 3, 12, 16, generator=g)
    normal = torch.zeros(1, 3, 12, 16)
    normal[:, 2] = 1.0
    guides = {"normal": normal, "depth": torch.full((1, 1, 12, 16), 2.0)}
    frames = [{"color": ref * (0.5 + torch.rand(1, 3, 12, 16, generator=g)), **guides} for _ in range(3)]
    here = _run_methods("local", frames, [ref] * 3, ["noisy", "bilateral"], 1, 0)
    there = _run_methods(backend, frames, [ref] * 3, ["noisy", "bilateral"], 1, 0)
    assert [r.name for r in there] == ["noisy", "bilateral"]
    for a, b in zip(here, there, strict=True):
        assert a.per_frame["relmse"] == b.per_frame["relmse"]


def test_cli_frames_and_the_evaluation_script_run_on_ray(backend, tmp_path):
    """`torchrt render --frames a:b --backend ray` and `denoise.evaluate --backend ray` give the local results."""
    from denoise.evaluate import main as evaluate_main
    from torchrt.cli import main as torchrt_main
    from torchrt.io import read_exr

    args = ["render", "scenes/animated_room.json", "--frames", "0:2", "--spp", "1", "--resolution", "16x12",
            "--max-depth", "2"]  # fmt: skip
    assert torchrt_main([*args, "-o", str(tmp_path / "ray"), "--backend", "ray"]) == 0
    assert torchrt_main([*args, "-o", str(tmp_path / "local")]) == 0
    for f in ("frame_0000.exr", "frame_0001.exr"):
        a, b = read_exr(tmp_path / "ray" / f), read_exr(tmp_path / "local" / f)
        assert set(a) == set(b) and all(torch.equal(a[k], b[k]) for k in a), f
    assert ray.is_initialized()  # the command joined this session and left it running
    ev = ["--scene", "scenes/animated_room.json", "--frames", "2", "--resolution", "16x12", "--reference-spp", "2",
          "--max-depth", "2", "--methods", "noisy,temporal", "--warmup", "1",
          "--cache-dir", str(tmp_path / "c")]  # fmt: skip
    assert evaluate_main([*ev, "--out", str(tmp_path / "ev_ray"), "--backend", "ray"]) == 0
    assert evaluate_main([*ev, "--out", str(tmp_path / "ev_local")]) == 0
    import json

    ray_numbers = json.loads((tmp_path / "ev_ray" / "results.json").read_text())["methods"]
    local_numbers = json.loads((tmp_path / "ev_local" / "results.json").read_text())["methods"]
    for m in ("noisy", "temporal"):
        assert ray_numbers[m]["per_frame"] == local_numbers[m]["per_frame"], m
