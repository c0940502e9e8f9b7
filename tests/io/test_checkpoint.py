"""Checkpoints of films and render state: bit-exact round trips, exact 64-bit EXR channels, atomic writes, errors."""

from __future__ import annotations

import json
import re

import numpy as np
import OpenEXR
import pytest
import torch

import torchrt.film.checkpoint as ckpt
from torchrt.film import Film, PixelStats
from torchrt.film.checkpoint import CHECKPOINT_ATTR, load_checkpoint, save_checkpoint
from torchrt.io import read_exr, read_exr_metadata, write_exr

W, H, C = 5, 4, 3
P = W * H
F64 = np.finfo(np.float64)
SPECIAL = [
    0.0, -0.0, float(F64.smallest_subnormal), -float(F64.smallest_subnormal), 1e-310, -2.5e-320,
    float(F64.tiny), float(F64.max), -float(F64.max), 1e300, 0.1, 1.0 + 2**-52, 16777217.0, 2.0**53 + 2,
]  # fmt: skip
BUFFERS = ("stats", "even", "odd")
FIELDS = ("count", "mean", "m2")


def bits64(t: torch.Tensor) -> torch.Tensor:
    return t.contiguous().view(torch.int64)


def random_f64(gen: torch.Generator, *shape: int) -> torch.Tensor:
    """Random float64 over ~600 decades, the special values at the start (no inf, no NaN)."""
    scale = 10.0 ** torch.randint(-300, 300, shape, generator=gen, dtype=torch.float64)
    t = torch.randn(*shape, generator=gen, dtype=torch.float64) * scale
    flat = t.view(-1)
    k = min(len(SPECIAL), flat.numel())
    flat[:k] = torch.tensor(SPECIAL[:k], dtype=torch.float64)
    return t


def sampled_film(gen: torch.Generator, w: int = W, h: int = H, c: int = C, passes: int = 6) -> Film:
    film = Film(h, w, c)
    index = 0
    for _ in range(passes):
        n = int(torch.randint(1, 50, (1,), generator=gen))
        pix = torch.randint(0, w * h, (n,), generator=gen)
        film.add(pix, torch.arange(index, index + n), torch.rand(n, c, generator=gen, dtype=torch.float64) * 4)
        index += n
    return film


def special_film(gen: torch.Generator, w: int = W, h: int = H, c: int = C) -> Film:
    """A film whose buffers hold random float64 bit patterns: subnormals, -0.0, huge values."""
    film = Film(h, w, c)
    for buffer in BUFFERS:
        count = random_f64(gen, w * h).abs()
        setattr(film, buffer, PixelStats(count, random_f64(gen, w * h, c), random_f64(gen, w * h, c)))
    return film


def assert_films_identical(a: Film, b: Film) -> None:
    assert (a.width, a.height, a.channels) == (b.width, b.height, b.channels)
    for buffer in BUFFERS:
        for field in FIELDS:
            x, y = getattr(getattr(a, buffer), field), getattr(getattr(b, buffer), field)
            assert x.dtype == y.dtype == torch.float64, (buffer, field)
            assert x.shape == y.shape, (buffer, field)
            assert torch.equal(x, y), (buffer, field)
            assert torch.equal(bits64(x), bits64(y)), (buffer, field)  # -0.0 and subnormals too


def files_in(folder):
    return sorted(p.name for p in folder.iterdir())


# --- round trips ----------------------------------------------------------------------------------------


def test_round_trip_special_values_bit_exact(tmp_path, gen):
    film = special_film(gen)
    assert (bits64(film.stats.mean) == bits64(torch.tensor(-0.0, dtype=torch.float64))).any()
    assert ((film.stats.mean != 0) & (film.stats.mean.abs() < F64.tiny)).any()  # subnormals present
    next_index = torch.randint(-(2**62), 2**62, (P,), generator=gen)
    next_index[:4] = torch.tensor([2**63 - 1, -(2**63), 0, -1])
    state = {
        "scene": "scenes/cornell.json", "seed": 1234, "spp": 37, "next_index": next_index,
        "options": {"integrator": "path", "max_depth": 8, "clamp": None, "t": 0.1, "tiny": 5e-324,
                    "big": 2**70, "inf": float("inf"), "name": "héllo ✓", "flags": [True, False]},
    }  # fmt: skip
    path = save_checkpoint(tmp_path / "ck.exr", film, state)
    assert path == tmp_path / "ck.exr"
    back, back_state = load_checkpoint(path, expect=(H, W, C))
    assert_films_identical(film, back)
    assert list(back_state) == list(state)
    assert back_state["next_index"].dtype == torch.int64
    assert torch.equal(back_state["next_index"], next_index)
    assert {k: v for k, v in back_state.items() if k != "next_index"} == {
        k: v for k, v in state.items() if k != "next_index"
    }
    assert files_in(tmp_path) == ["ck.exr"]  # no temporary file left behind


def test_round_trip_of_a_sampled_film_and_resume_is_bit_identical(tmp_path, gen):
    """Rendering passes 1..3, checkpointing, loading and rendering 4..6 gives the uninterrupted film."""
    passes = []
    index = 0
    for _ in range(6):
        n = int(torch.randint(1, 60, (1,), generator=gen))
        passes.append((torch.randint(0, P, (n,), generator=gen), torch.arange(index, index + n),
                       torch.randn(n, C, generator=gen, dtype=torch.float64)))  # fmt: skip
        index += n
    full = Film(H, W, C)
    for p in passes:
        full.add(*p)
    part = Film(H, W, C)
    for p in passes[:3]:
        part.add(*p)
    resumed, state = load_checkpoint(save_checkpoint(tmp_path / "ck.exr", part, {"passes": 3}), expect=(H, W, C))
    assert_films_identical(part, resumed)
    for p in passes[state["passes"] :]:
        resumed.add(*p)
    assert_films_identical(full, resumed)


@pytest.mark.parametrize(("w", "h", "c"), [(1, 1, 1), (3, 2, 2), (2, 3, 5), (7, 1, 3)])
def test_round_trip_sizes_and_channel_counts(tmp_path, gen, w, h, c):
    film = special_film(gen, w, h, c)
    back, state = load_checkpoint(save_checkpoint(tmp_path / "ck.exr", film, {}), expect=(h, w, c))
    assert_films_identical(film, back)
    assert state == {}


def test_empty_film_round_trip(tmp_path):
    film = Film(2, 3)
    back, _ = load_checkpoint(save_checkpoint(tmp_path / "e.exr", film, {"spp": 0}))
    assert_films_identical(film, back)


def test_state_tensor_dtypes_and_shapes_round_trip(tmp_path, gen):
    state = {
        "i32": torch.randint(-(2**31), 2**31 - 1, (P,), generator=gen, dtype=torch.int32),
        "u8": torch.randint(0, 256, (P, 2), generator=gen, dtype=torch.uint8),
        "mask": torch.rand(P, generator=gen) < 0.5,
        "f32": torch.randn(P, 3, generator=gen) * 1e-39,  # float32 subnormals
        "f64": random_f64(gen, P, 4),
        "i64": torch.randint(-(2**62), 2**62, (P, 7), generator=gen),
        "seed": 3,
    }
    _, back = load_checkpoint(save_checkpoint(tmp_path / "s.exr", Film(H, W), state))
    assert list(back) == list(state)
    for key, value in state.items():
        if isinstance(value, torch.Tensor):
            assert back[key].dtype == value.dtype and back[key].shape == value.shape, key
            assert torch.equal(back[key], value), key
    assert torch.equal(bits64(back["f64"]), bits64(state["f64"]))
    assert torch.equal(back["f32"].view(torch.int32), state["f32"].view(torch.int32))


def test_load_to_a_named_device(tmp_path, gen):
    film = sampled_film(gen)
    back, state = load_checkpoint(save_checkpoint(tmp_path / "d.exr", film, {"n": torch.arange(P)}), device="cpu")
    assert back.stats.mean.device.type == "cpu" and state["n"].device.type == "cpu"
    assert_films_identical(film, back)


# --- file layout: preview, exact channels, header ---------------------------------------------------------


def test_preview_is_an_ordinary_rgb_exr(tmp_path, gen):
    film = sampled_film(gen)
    path = save_checkpoint(tmp_path / "ck.exr", film, {"spp": 6, "next_index": torch.arange(P)})
    images = read_exr(path)
    assert next(iter(images)) == "color"
    want = film.mean().float().reshape(H, W, C).permute(2, 0, 1)[None]
    assert torch.equal(images["color"], want)
    with OpenEXR.File(str(path), separate_channels=True) as f:
        header, channels = dict(f.header()), {name: ch.type() for name, ch in f.channels().items()}
    assert {channels[c] for c in "RGB"} == {OpenEXR.FLOAT}
    assert header["compression"] == OpenEXR.ZIP_COMPRESSION
    exact = {n for n in channels if n not in "RGB"}
    assert all(channels[n] == OpenEXR.UINT for n in exact)
    assert {"film.stats.mean.R.hi", "film.stats.mean.B.lo", "film.odd.count.R.hi", "state.next_index.R.lo"} <= exact
    assert len(exact) == 2 * (3 * (1 + C + C) + 1)
    meta = read_exr_metadata(path)
    assert set(meta) == {CHECKPOINT_ATTR}  # the exact-channel declaration is structural
    desc = json.loads(meta[CHECKPOINT_ATTR])
    assert desc["film"] == {"width": W, "height": H, "channels": C}
    assert desc["state"] == {"spp": 6}
    assert desc["tensors"] == {"next_index": {"dtype": "int64", "shape": [P]}}


@pytest.mark.parametrize(("c", "rgb"), [(1, [0, 0, 0]), (2, [0, 1, None]), (5, [0, 1, 2])])
def test_preview_of_other_channel_counts(tmp_path, gen, c, rgb):
    film = sampled_film(gen, c=c)
    color = read_exr(save_checkpoint(tmp_path / "ck.exr", film, {}))["color"][0]
    mean = film.mean().float().reshape(H, W, c)
    for plane, src in zip(color, rgb, strict=True):
        assert torch.equal(plane, mean[..., src] if src is not None else torch.zeros(H, W))


def test_exact_exr_channels_keep_every_bit(tmp_path, gen):
    nan_bits = [0x7FF8000000000000, 0x7FF0000000000001, 0xFFF8000000000123, 0x7FF0000000000000, 0x8000000000000000]
    f = random_f64(gen, 1, 6, 3, 4)  # six components: named 0..5
    f.view(-1)[-5:] = torch.from_numpy(np.array(nan_bits, dtype=np.uint64).view(np.float64))  # NaNs, inf, -0.0
    i = torch.randint(-(2**62), 2**62, (2, 3, 4), generator=gen)
    i.view(-1)[:2] = torch.tensor([2**63 - 1, -(2**63)])
    color = torch.rand(1, 3, 3, 4, generator=gen)
    path = write_exr(tmp_path / "x.exr", {"color": color}, {"spp": 2}, exact={"f": f, "i": i})
    back = read_exr(path)
    assert list(back) == ["color", "f", "i"]
    assert back["f"].dtype == torch.float64 and back["f"].shape == (1, 6, 3, 4)
    assert torch.equal(bits64(back["f"]), bits64(f))
    assert back["i"].dtype == torch.int64 and torch.equal(back["i"], i[None])
    assert torch.equal(back["color"], color)
    assert read_exr_metadata(path) == {"spp": 2}
    with OpenEXR.File(str(path), separate_channels=True) as g:
        ch = {name: c.pixels.copy() for name, c in g.channels().items()}
    assert {"f.0.hi", "f.5.lo", "i.R.hi", "i.G.lo"} <= set(ch)
    b = f[0, 0, 0, 0].view(torch.int64).item() & (2**64 - 1)  # hi/lo hold the top/bottom 32 bits
    assert (int(ch["f.0.hi"][0, 0]), int(ch["f.0.lo"][0, 0])) == (b >> 32, b & (2**32 - 1))


def test_exact_only_file_and_undeclared_uint_still_float32(tmp_path):
    t = torch.tensor([[[1.5, -0.0]]], dtype=torch.float64)
    back = read_exr(write_exr(tmp_path / "e.exr", {}, exact={"v": t}))
    assert list(back) == ["v"] and torch.equal(bits64(back["v"][0]), bits64(t))
    path = tmp_path / "foreign.exr"
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION}, {"v.R.hi": np.full((1, 2), 7, np.uint32)}) as f:
        f.write(str(path))  # no declaration: UINT channels are read as float32 as before
    back = read_exr(path)
    assert list(back) == ["v.R"] and back["v.R"].dtype == torch.float32 and back["v.R"].flatten().tolist() == [7.0, 7.0]


def test_exact_exr_channel_errors(tmp_path):
    color = {"color": torch.zeros(1, 3, 2, 2)}
    with pytest.raises(TypeError, match=r"exact channel 'x' must be float64 or int64, got torch.float32"):
        write_exr(tmp_path / "x.exr", color, exact={"x": torch.zeros(1, 2, 2)})
    with pytest.raises(ValueError, match=r"channel 'color' is given both as an exact and as a float32 channel"):
        write_exr(tmp_path / "x.exr", color, exact={"color": torch.zeros(1, 2, 2, dtype=torch.float64)})
    with pytest.raises(ValueError, match=r"channel 'x' is 3x2 \(HxW\) but channel 'color' is 2x2"):
        write_exr(tmp_path / "x.exr", color, exact={"x": torch.zeros(1, 3, 2, dtype=torch.int64)})
    with pytest.raises(ValueError, match=r"exact channel 'x' must be \(1,C,H,W\) or \(C,H,W\)"):
        write_exr(tmp_path / "x.exr", color, exact={"x": torch.zeros(2, 2, dtype=torch.int64)})
    with pytest.raises(ValueError, match=r"metadata key 'torchrt\.exact' is a structural"):
        write_exr(tmp_path / "x.exr", color, {"torchrt.exact": "{}"})
    assert not (tmp_path / "x.exr").exists()
    good = write_exr(tmp_path / "g.exr", color, exact={"x": torch.zeros(1, 2, 2, dtype=torch.int64)})
    with OpenEXR.File(str(good), separate_channels=True) as f:
        header, channels = dict(f.header()), {n: c.pixels.copy() for n, c in f.channels().items()}
    bad = tmp_path / "bad.exr"
    with OpenEXR.File(header, {n: px for n, px in channels.items() if n != "x.R.lo"}) as f:
        f.write(str(bad))
    with pytest.raises(ValueError, match=re.escape(str(bad)) + r".*exact channel 'x' misses its EXR channel 'x.R.lo'"):
        read_exr(bad)
    with OpenEXR.File(header | {"torchrt.exact": "{not json"}, channels) as f:
        f.write(str(bad))
    with pytest.raises(ValueError, match=re.escape(str(bad)) + r".*malformed 'torchrt.exact' header attribute"):
        read_exr(bad)


# --- atomic writes ------------------------------------------------------------------------------------------


def test_non_serialisable_state_leaves_the_old_checkpoint(tmp_path, gen):
    film = sampled_film(gen)
    path = save_checkpoint(tmp_path / "ck.exr", film, {"spp": 1})
    before = path.read_bytes()
    with pytest.raises(TypeError, match=r"checkpoint state is not JSON-serialisable.*object"):
        save_checkpoint(path, Film(H, W), {"spp": 2, "options": {"callback": object()}})
    assert path.read_bytes() == before
    assert files_in(tmp_path) == ["ck.exr"]
    back, state = load_checkpoint(path)
    assert state == {"spp": 1}
    assert_films_identical(film, back)


def test_failure_mid_write_leaves_the_old_checkpoint(tmp_path, gen, monkeypatch):
    film = sampled_film(gen)
    path = save_checkpoint(tmp_path / "ck.exr", film, {"spp": 1})
    before = path.read_bytes()
    written = []

    def half_write(target, *args, **kwargs):  # writes half a file, then the disk "fills up"
        written.append(target)
        target.write_bytes(before[: len(before) // 2])
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(ckpt, "write_exr", half_write)
    with pytest.raises(OSError, match="No space left"):
        save_checkpoint(path, sampled_film(gen), {"spp": 2})
    assert written and written[0] != path and written[0].parent == path.parent
    assert path.read_bytes() == before
    assert files_in(tmp_path) == ["ck.exr"]  # the partial temporary file is removed

    def interrupted(*args, **kwargs):  # Ctrl-C after the new file is written, before it is moved in place
        raise KeyboardInterrupt

    monkeypatch.undo()
    monkeypatch.setattr(ckpt.os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, sampled_film(gen), {"spp": 3})
    assert path.read_bytes() == before
    assert files_in(tmp_path) == ["ck.exr"]


def test_overwrite_and_parent_folders(tmp_path, gen):
    path = tmp_path / "a" / "b" / "ck.exr"
    save_checkpoint(str(path), sampled_film(gen), {"spp": 1})
    second = special_film(gen, 2, 2, 3)
    save_checkpoint(path, second, {"spp": 2})
    back, state = load_checkpoint(str(path))
    assert state == {"spp": 2}
    assert_films_identical(second, back)
    assert files_in(path.parent) == ["ck.exr"]


# --- errors -----------------------------------------------------------------------------------------------


def test_missing_file(tmp_path):
    missing = tmp_path / "nope.exr"
    with pytest.raises(FileNotFoundError, match="no such checkpoint file.*" + re.escape(str(missing))):
        load_checkpoint(missing)


def test_plain_exr_is_not_a_checkpoint(tmp_path):
    plain = write_exr(tmp_path / "plain.exr", {"color": torch.zeros(1, 3, 2, 2)}, {"spp": 4})
    pattern = re.escape(str(plain)) + r": not a torchrt checkpoint: the EXR header has no 'torchrt\.checkpoint'"
    with pytest.raises(ValueError, match=pattern):
        load_checkpoint(plain)


@pytest.mark.parametrize(
    ("attr", "message"),
    [
        ("{not json", r"not a torchrt checkpoint: its 'torchrt.checkpoint' attribute is not JSON"),
        ('{"format": "other"}', r"not a torchrt checkpoint: 'torchrt.checkpoint' does not name"),
        ('{"format": "torchrt-checkpoint", "version": 99}', r"torchrt checkpoint version 99 is not supp"),
        ('{"format": "torchrt-checkpoint", "version": 1}', r"malformed torchrt checkpoint.*lacks the film size"),
    ],
)
def test_bad_checkpoint_attribute(tmp_path, attr, message):
    path = write_exr(tmp_path / "bad.exr", {"color": torch.zeros(1, 3, 2, 2)}, {CHECKPOINT_ATTR: attr})
    with pytest.raises(ValueError, match=re.escape(str(path)) + ": " + message):
        load_checkpoint(path)


def test_not_an_exr_file(tmp_path):
    bad = tmp_path / "ck.exr"
    bad.write_bytes(b"definitely not an exr")
    with pytest.raises(ValueError, match=r"not a torchrt checkpoint: " + re.escape(str(bad)) + ": not an OpenEXR file"):
        load_checkpoint(bad)


def test_checkpoint_missing_a_buffer_names_it(tmp_path, gen):
    film = sampled_film(gen)
    path = save_checkpoint(tmp_path / "ck.exr", film, {"next_index": torch.arange(P)})
    attr = read_exr_metadata(path)[CHECKPOINT_ATTR]
    exact = ckpt._film_channels(film)
    del exact["film.odd.m2"]
    cut = write_exr(tmp_path / "cut.exr", {"color": torch.zeros(1, 3, H, W)}, {CHECKPOINT_ATTR: attr}, exact=exact)
    missing = r"missing exact channel\(s\) film\.odd\.m2, state\.next_index"
    pattern = re.escape(str(cut)) + r": incomplete torchrt checkpoint: " + missing
    with pytest.raises(ValueError, match=pattern):
        load_checkpoint(cut)


def test_expect_mismatch(tmp_path, gen):
    path = save_checkpoint(tmp_path / "ck.exr", sampled_film(gen), {})
    pattern = re.escape(str(path)) + r": the checkpoint's film is 5x4 with 3 channels, but 8x4 with 3 channels is"
    with pytest.raises(ValueError, match=pattern):
        load_checkpoint(path, expect=(4, 8, 3))
    with pytest.raises(ValueError, match="5x4 with 3 channels, but 5x4 with 1 channels"):
        load_checkpoint(path, expect=(4, 5, 1))
    with pytest.raises(TypeError, match=r"expect must be \(height, width, channels\)"):
        load_checkpoint(path, expect=(5, 4))
    load_checkpoint(path, expect=(H, W, C))


def test_bad_state_and_film(tmp_path):
    film = Film(H, W)
    with pytest.raises(ValueError, match=r"state\['rng'\] is a tensor of shape \[4\]; only per-pixel tensors"):
        save_checkpoint(tmp_path / "x.exr", film, {"rng": torch.zeros(4, dtype=torch.int64)})
    with pytest.raises(TypeError, match=r"state\['z'\] has dtype torch.complex64"):
        save_checkpoint(tmp_path / "x.exr", film, {"z": torch.zeros(P, dtype=torch.complex64)})
    with pytest.raises(TypeError, match="checkpoint state keys must be str, got 3"):
        save_checkpoint(tmp_path / "x.exr", film, {3: 1})
    with pytest.raises(TypeError, match="checkpoint state must be a dict, got list"):
        save_checkpoint(tmp_path / "x.exr", film, [1])
    with pytest.raises(TypeError, match=r"needs a torchrt\.film\.Film, got dict"):
        save_checkpoint(tmp_path / "x.exr", {}, {})
    film.odd.m2 = film.odd.m2.float()
    with pytest.raises(ValueError, match=r"film.odd.m2 must be a float64 tensor of shape \[20, 3\], got torch.float32"):
        save_checkpoint(tmp_path / "x.exr", film, {})
    assert files_in(tmp_path) == []
