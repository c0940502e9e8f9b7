"""The in-process execution layer: split renders equal one render, frames persist, failures name their unit."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

import torchrt
from torchrt.execution import (
    LocalBackend,
    RenderUnit,
    UnitError,
    frame_path,
    get_backend,
    render_frames,
    render_passes,
    split_samples,
)
from torchrt.execution import renders as renders_module

ROOT = Path(__file__).resolve().parents[2]
CORNELL = ROOT / "scenes" / "cornell_box.json"
ROOM = ROOT / "scenes" / "animated_room.json"


def assert_same(a, b):
    assert set(a) == set(b)
    for name in a:
        assert torch.equal(a[name], b[name]), name


@pytest.fixture(scope="module")
def scene():
    return torchrt.load_scene(CORNELL, resolution=[24, 16])


def test_split_samples():
    assert split_samples(6, 3) == [(0, 2), (2, 4), (4, 6)]
    assert split_samples(5, 5) == [(i, i + 1) for i in range(5)]
    with pytest.raises(ValueError, match="passes"):
        split_samples(4, 5)


def test_passes_equal_one_render(scene):
    kw = {"sampler": "independent", "seed": 2, "max_depth": 4}
    ref = torchrt.render(scene, spp=6, **kw)
    out = render_passes(scene, spp=6, passes=3, progress=False, **kw)
    assert_same(ref, out)
    # from a path, with load overrides
    out = render_passes(CORNELL, 6, 3, overrides={"resolution": [24, 16]}, progress=False, **kw)
    assert_same(ref, out)


def test_passes_refuse_bad_arguments_before_running(scene):
    with pytest.raises(ValueError, match="no option"):
        render_passes(scene, 4, 2, max_dept=3, progress=False)
    with pytest.raises(ValueError, match="passes"):
        render_passes(scene, 4, 0, progress=False)


def test_frames_write_exrs_and_a_rerun_skips_them(tmp_path, monkeypatch):
    kw = {"seed": 1}
    res = {"resolution": [32, 24]}
    outs = render_frames(ROOM, range(2), 1, out_dir=tmp_path, overrides=res, progress=False, **kw)
    files = [frame_path(tmp_path, f) for f in range(2)]
    assert [p.name for p in files] == ["frame_0000.exr", "frame_0001.exr"]
    assert all(p.is_file() for p in files)
    # each frame is the render of that frame, with the frame index decorrelating its noise
    ref1 = torchrt.render(torchrt.load_scene(ROOM, frame=1, **res), spp=1, frame=1, **kw)
    assert_same(outs[1], ref1)
    assert not torch.equal(outs[0]["color"], outs[1]["color"])
    stamps = [p.stat().st_mtime_ns for p in files]
    calls = []
    real = renders_module.render_frame
    monkeypatch.setattr(renders_module, "render_frame", lambda s, u: calls.append(u.frame) or real(s, u))
    again = render_frames(ROOM, [0, 1, 2], 1, out_dir=tmp_path, overrides=res, progress=False, **kw)
    assert calls == [2]  # only the missing frame ran
    assert [p.stat().st_mtime_ns for p in files] == stamps
    assert frame_path(tmp_path, 2).is_file()
    for a, b in zip(outs, again[:2], strict=True):
        assert_same(a, b)
    # a file of another render is refused, not mixed in
    with pytest.raises(ValueError, match="not made by this render"):
        render_frames(ROOM, [0], 2, out_dir=tmp_path, overrides=res, progress=False, **kw)


def test_frames_refuse_a_frame_keyword_and_repeats():
    with pytest.raises(ValueError, match="frames"):
        render_frames(ROOM, [0], 1, frame=3)
    with pytest.raises(ValueError, match="repeat"):
        render_frames(ROOM, [1, 1], 1)


def test_unknown_backend_is_a_clear_error():
    with pytest.raises(ValueError, match=r"unknown backend 'dask'; available: local, ray"):
        get_backend("dask")
    with pytest.raises(ValueError, match="local backend takes no address"):
        get_backend("local", address="auto")
    assert isinstance(get_backend("local"), LocalBackend)


def test_ray_backend_takes_its_address_from_the_environment(monkeypatch):
    from torchrt.execution import RayBackend

    monkeypatch.setenv("RAY_ADDRESS", "10.0.0.1:6379")
    assert RayBackend().address == "10.0.0.1:6379"
    assert RayBackend(address="auto").address == "auto"
    monkeypatch.delenv("RAY_ADDRESS")
    assert RayBackend(num_workers=2).address is None  # nothing connects until the first map
    with pytest.raises(ValueError, match="num_workers"):
        RayBackend(num_workers=0)


FAILING: set[int] = set()
CALLS: list[int] = []


def _cell(shared, item):
    CALLS.append(item)
    if item in FAILING:
        raise RuntimeError(f"cell {item} diverged")
    return {"item": item, "shared": shared}


def test_a_failing_unit_names_itself_and_the_others_are_kept(tmp_path, monkeypatch):
    items = [0, 1, 2, 3]
    monkeypatch.setattr(sys.modules[__name__], "FAILING", {2})
    with pytest.raises(UnitError, match=r"unit 2 2 failed: RuntimeError: cell 2 diverged; 3 of 4 units finished") as e:
        LocalBackend().map(_cell, items, shared="s", progress=False, cache_dir=tmp_path)
    assert sorted(e.value.completed) == [0, 1, 3]
    assert [f[0] for f in e.value.failures] == [2]
    assert isinstance(e.value.__cause__, RuntimeError)
    assert len(list(tmp_path.glob("*.pt"))) == 3
    # once the cause is fixed, a rerun takes the three from the cache and runs only the failed one
    FAILING.clear()
    CALLS.clear()
    out = LocalBackend().map(_cell, items, shared="s", progress=False, cache_dir=tmp_path)
    assert out == [{"item": i, "shared": "s"} for i in items]
    assert CALLS == [2]


def test_map_cache_skips_finished_units(tmp_path):
    calls = []

    def cell(shared, item):
        calls.append(item)
        return (shared, item.frame * 10)

    units = [RenderUnit("a.json", f, 0, 4, 4, {"seed": f}) for f in range(3)]
    got = []
    first = LocalBackend().map(
        cell, units, shared="x", progress=False, cache_dir=tmp_path, on_result=lambda i, r: got.append(i)
    )
    assert got == [0, 1, 2] and len(calls) == 3
    assert sorted(p.name.split("_s")[0] for p in tmp_path.glob("*.pt")) == ["frame0000", "frame0001", "frame0002"]
    assert LocalBackend().map(cell, units, shared="x", progress=False, cache_dir=tmp_path) == first
    assert len(calls) == 3


def test_local_backend_does_not_import_ray():
    code = (
        "import sys, torchrt\n"
        "from torchrt.execution import render_passes\n"
        "cam = {'type': 'perspective', 'resolution': [4, 3]}\n"
        "s = torchrt.load_scene({'camera': cam, 'shapes': [{'type': 'sphere'}]})\n"
        "render_passes(s, 2, 2, backend='local', integrator='ao', progress=False)\n"
        "assert 'ray' not in sys.modules, 'ray was imported'\n"
    )
    env = {**os.environ, "TORCHRT_COMPILE": "0"}
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, env=env, timeout=120)


def test_ray_backend_without_ray_names_the_install():
    code = (
        "import sys; sys.modules['ray'] = None\n"
        "from torchrt.execution import get_backend\n"
        "try:\n"
        "    get_backend('ray').map(lambda s, i: i, [1], progress=False)\n"
        "except ImportError as e:\n"
        "    assert 'pip install ray' in str(e), e\n"
        "else:\n"
        "    raise SystemExit('no ImportError')\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=120)
