"""Multi-layer EXR I/O: bit-exact float32 round trips, channel naming, metadata and errors."""

from __future__ import annotations

import re

import numpy as np
import OpenEXR
import pytest
import torch

from torchrt.channels import CHANNELS, RenderOutput
from torchrt.io import EXR_CHANNELS, read_exr, read_exr_metadata, write_exr

H, W = 7, 5

#: The naming the files promise (documented in torchrt.io.exr); a change here is a format change.
EXPECTED_NAMES = {
    "color": ("R", "G", "B"),
    "albedo": ("albedo.R", "albedo.G", "albedo.B"),
    "normal": ("normal.X", "normal.Y", "normal.Z"),
    "depth": ("depth.Z",),
    "position": ("position.X", "position.Y", "position.Z"),
    "mesh_id": ("mesh_id.id",),
    "emission": ("emission.R", "emission.G", "emission.B"),
    "motion": ("motion.X", "motion.Y"),
    "variance": ("variance.R", "variance.G", "variance.B"),
    "relative_variance": ("relative_variance.R", "relative_variance.G", "relative_variance.B"),
    "moments": ("moments.M1", "moments.M2"),
    "spp": ("spp.Y",),
    "nonfinite": ("nonfinite.R", "nonfinite.G", "nonfinite.B"),
}

F32 = np.finfo(np.float32)
SPECIAL = [
    float("inf"), float("-inf"), -1.0, 0.0, -0.0, 1e-30, 3e38, float(F32.max), float(F32.tiny),
    float(F32.smallest_subnormal), -float(F32.smallest_subnormal), 1e-40, 1.0, 16777217.0,
]  # fmt: skip


def render(gen: torch.Generator, h: int = H, w: int = W) -> dict[str, torch.Tensor]:
    """Every CHANNELS entry with random data, special values at the start, and a NaN."""
    out = {}
    for i, (name, c) in enumerate(CHANNELS.items()):
        scale = 10.0 ** torch.randint(-30, 30, (1, c, h, w), generator=gen)
        t = (torch.randn(1, c, h, w, generator=gen) * scale).float()
        flat = t.view(-1)
        k = len(SPECIAL)
        flat[i : i + k] = torch.tensor(SPECIAL, dtype=torch.float32)
        flat[-1] = float("nan")
        out[name] = t
    out["depth"][0, 0, 0, :] = float("inf")  # background rows
    out["mesh_id"][0, 0, -1, :] = -1.0
    return out


def bits(t: torch.Tensor) -> torch.Tensor:
    return t.contiguous().view(torch.int32)


def assert_bit_exact(a: torch.Tensor, b: torch.Tensor) -> None:
    assert a.dtype == b.dtype == torch.float32
    assert a.shape == b.shape
    assert torch.equal(a.isnan(), b.isnan())
    fin = ~a.isnan()
    assert torch.equal(bits(a)[fin], bits(b)[fin])  # also -0.0 vs 0.0 and subnormals
    assert torch.equal(a.nan_to_num(0.0), b.nan_to_num(0.0))


def test_naming_table_covers_every_channel():
    assert EXR_CHANNELS == EXPECTED_NAMES
    assert set(EXR_CHANNELS) == set(CHANNELS)
    assert all(len(EXR_CHANNELS[n]) == c for n, c in CHANNELS.items())


def test_round_trip_every_channel_bit_exact(tmp_path, gen):
    images = render(gen)
    path = write_exr(tmp_path / "out.exr", RenderOutput(images))
    assert path == tmp_path / "out.exr"
    back = read_exr(path)
    assert list(back) == list(CHANNELS)
    for name, t in images.items():
        assert back[name].shape == (1, CHANNELS[name], H, W)
        assert_bit_exact(t, back[name])


@pytest.mark.parametrize("name", list(CHANNELS))
def test_round_trip_single_channel_and_chw(tmp_path, gen, name):
    t = render(gen)[name]
    back = read_exr(write_exr(tmp_path / f"{name}.exr", {name: t[0]}))  # (C,H,W) input
    assert list(back) == [name]
    assert_bit_exact(t, back[name])


def test_nan_payload_survives(tmp_path):
    payloads = [0x7FC00000, 0x7FC00001, 0xFFC00000, 0x7F800001, 0x7FBFFFFF, 0, 0x80000000, 1, 0x7F7FFFFF, 0x7F800000]
    t = torch.from_numpy(np.array(payloads, dtype=np.uint32).view(np.float32)).reshape(1, 1, 2, 5)
    assert t.isnan().sum() == 5  # quiet and signalling NaNs with payloads, both signs
    back = read_exr(write_exr(tmp_path / "nan.exr", {"depth": t}))["depth"]
    assert torch.equal(bits(back), bits(t))


def test_file_layout_float32_zip_and_color_as_rgb(tmp_path, gen):
    path = write_exr(tmp_path / "layout.exr", render(gen))
    with OpenEXR.File(str(path), separate_channels=True) as f:
        header, channels = dict(f.header()), dict(f.channels())  # File.__exit__ empties its dicts
    assert set(channels) == {n for names in EXPECTED_NAMES.values() for n in names}
    assert {"R", "G", "B"} <= set(channels)
    assert not any(n.startswith("color") for n in channels)
    for name, ch in channels.items():
        assert ch.type() == OpenEXR.FLOAT, name
        assert ch.pixels.dtype == np.float32, name
        assert ch.pixels.shape == (H, W), name
    assert header["compression"] == OpenEXR.ZIP_COMPRESSION
    lo, hi = header["dataWindow"]
    assert (hi - lo + 1).tolist() == [W, H]


def test_color_planes_land_in_r_g_b(tmp_path):
    color = torch.stack([torch.full((3, 4), v) for v in (1.0, 2.0, 3.0)])[None]
    path = write_exr(tmp_path / "c.exr", {"color": color})
    with OpenEXR.File(str(path), separate_channels=True) as f:
        ch = f.channels()
        assert sorted(ch) == ["B", "G", "R"]
        assert [float(ch[c].pixels[0, 0]) for c in "RGB"] == [1.0, 2.0, 3.0]


def test_generic_channels_round_trip(tmp_path, gen):
    images = {f"aov{c}": torch.randn(1, c, H, W, generator=gen) for c in (1, 2, 3, 4)}
    images["color"] = torch.rand(1, 3, H, W, generator=gen)
    path = write_exr(tmp_path / "g.exr", images)
    with OpenEXR.File(str(path), separate_channels=True) as f:
        assert {"aov1.R", "aov2.R", "aov2.G", "aov4.A"} <= set(f.channels())
    back = read_exr(path)
    assert list(back) == ["color", "aov1", "aov2", "aov3", "aov4"]
    for name, t in images.items():
        assert_bit_exact(t, back[name])


def test_float64_and_grad_input_are_written_as_float32(tmp_path):
    t = torch.tensor([[[[0.1, 1e300]]]], dtype=torch.float64, requires_grad=True)
    back = read_exr(write_exr(tmp_path / "d.exr", {"depth": t}))["depth"]
    assert_bit_exact(t.detach().float(), back)


def test_metadata_round_trip(tmp_path):
    meta = {"spp": 64, "seed": -7, "sampler": "sobol", "integrator": "path", "scene": "scenes/cornell.json",
            "exposure": 0.1, "sigma": 1e-300, "big": 2**31 - 1, "unicode": "héllo ✓", "empty": ""}  # fmt: skip
    path = write_exr(tmp_path / "m.exr", {"color": torch.zeros(1, 3, 2, 2)}, meta)
    back = read_exr_metadata(path)
    assert back == meta
    assert type(back["spp"]) is int and type(back["exposure"]) is float
    with OpenEXR.File(str(path), header_only=True) as f:
        assert f.header()["sampler"] == "sobol"


def test_metadata_numpy_scalars_and_none(tmp_path):
    path = write_exr(tmp_path / "n.exr", {"spp": torch.ones(1, 1, 1, 1)}, {"a": np.int64(3), "b": np.float32(0.5)})
    assert read_exr_metadata(path) == {"a": 3, "b": 0.5}
    assert read_exr_metadata(write_exr(tmp_path / "e.exr", {"spp": torch.ones(1, 1, 1, 1)})) == {}


def test_creates_parent_folders_and_overwrites(tmp_path):
    path = tmp_path / "a" / "b" / "c.exr"
    write_exr(str(path), {"depth": torch.ones(1, 1, 2, 2)})
    write_exr(path, {"depth": torch.zeros(1, 1, 3, 3)})
    assert read_exr(str(path))["depth"].shape == (1, 1, 3, 3)


def test_reads_half_files_and_foreign_layers(tmp_path):
    half = np.arange(6, dtype=np.float16).reshape(2, 3) / 4
    path = tmp_path / "foreign.exr"
    channels = {"R": half, "G": half, "B": half, "A": half, "N.Z": half, "N.X": half, "N.Y": half}
    with OpenEXR.File({"compression": OpenEXR.PIZ_COMPRESSION, "owner": "someone"}, channels) as f:
        f.write(str(path))
    back = read_exr(path)
    assert list(back) == ["color", "A", "N"]
    assert back["color"].dtype == torch.float32
    assert torch.equal(back["color"][0, 1], torch.from_numpy(half.astype(np.float32)))
    assert back["N"].shape == (1, 3, 2, 3)
    assert read_exr_metadata(path) == {"owner": "someone"}


# --- errors ---------------------------------------------------------------------------------------------


def test_missing_file(tmp_path):
    missing = tmp_path / "nope.exr"
    with pytest.raises(FileNotFoundError, match=re.escape(str(missing))):
        read_exr(missing)
    with pytest.raises(FileNotFoundError, match=re.escape(str(missing))):
        read_exr_metadata(missing)


@pytest.mark.parametrize("content", [b"", b"hello, not an exr", b"\x89PNG\r\n\x1a\n" + bytes(32)])
def test_not_an_exr_file(tmp_path, content):
    bad = tmp_path / "bad.exr"
    bad.write_bytes(content)
    with pytest.raises(ValueError, match=re.escape(str(bad)) + ".*not an OpenEXR file"):
        read_exr(bad)
    with pytest.raises(ValueError, match=re.escape(str(bad))):
        read_exr_metadata(bad)


def test_truncated_exr_file(tmp_path):
    good = write_exr(tmp_path / "good.exr", {"color": torch.rand(1, 3, 16, 16)})
    cut = tmp_path / "cut.exr"
    cut.write_bytes(good.read_bytes()[:40])
    with pytest.raises(ValueError, match=re.escape(str(cut)) + ".*cannot read"):
        read_exr(cut)


def test_folder_is_not_a_file(tmp_path):
    with pytest.raises(IsADirectoryError, match=re.escape(str(tmp_path))):
        read_exr(tmp_path)


@pytest.mark.parametrize(
    ("name", "shape", "expected"),
    [
        ("color", (1, 4, 2, 2), r"(1,3,H,W) or (3,H,W)"),
        ("color", (2, 3, 2, 2), r"(1,3,H,W) or (3,H,W)"),
        ("depth", (1, 3, 2, 2), r"(1,1,H,W) or (1,H,W)"),
        ("depth", (2, 2), r"(1,1,H,W) or (1,H,W)"),
        ("motion", (1, 3, 2, 2), r"(1,2,H,W) or (2,H,W)"),
        ("mesh_id", (1, 1, 1, 2, 2), r"(1,1,H,W) or (1,H,W)"),
        ("normal", (1, 3, 0, 2), r"(1,3,H,W) or (3,H,W)"),
        ("custom", (1, 5, 2, 2), r"(1,C,H,W) or (C,H,W) with C in 1..4"),
        ("custom", (3,), r"(1,C,H,W) or (C,H,W) with C in 1..4"),
    ],
)
def test_wrong_shape_names_channel_and_expected_shape(tmp_path, name, shape, expected):
    pattern = rf"channel '{name}' must be {re.escape(expected)}.*got {re.escape(str(list(shape)))}"
    with pytest.raises(ValueError, match=pattern):
        write_exr(tmp_path / "x.exr", {name: torch.zeros(shape)})
    assert not (tmp_path / "x.exr").exists()


def test_nan_is_not_rejected(tmp_path):
    t = torch.full((1, 3, 2, 2), float("nan"))
    assert read_exr(write_exr(tmp_path / "nan.exr", {"color": t}))["color"].isnan().all()


def test_different_sizes(tmp_path):
    with pytest.raises(ValueError, match=r"channel 'depth' is 3x2 \(HxW\) but channel 'color' is 2x2"):
        write_exr(tmp_path / "x.exr", {"color": torch.zeros(1, 3, 2, 2), "depth": torch.zeros(1, 1, 3, 2)})


def test_empty_and_non_tensor_and_integer_channels(tmp_path):
    with pytest.raises(ValueError, match="non-empty mapping"):
        write_exr(tmp_path / "x.exr", {})
    with pytest.raises(TypeError, match=r"channel 'depth' must be a torch\.Tensor"):
        write_exr(tmp_path / "x.exr", {"depth": np.zeros((1, 1, 2, 2), np.float32)})
    with pytest.raises(TypeError, match=r"channel 'mesh_id' must be a floating-point tensor, got torch.int64"):
        write_exr(tmp_path / "x.exr", {"mesh_id": torch.zeros(1, 1, 2, 2, dtype=torch.int64)})
    with pytest.raises(ValueError, match="no NUL"):
        write_exr(tmp_path / "x.exr", {"a\0b": torch.zeros(1, 1, 2, 2)})
    with pytest.raises(ValueError, match="255 bytes"):
        write_exr(tmp_path / "x.exr", {"x" * 254: torch.zeros(1, 1, 2, 2)})  # + ".R" is too long


def test_bad_metadata(tmp_path):
    color = {"color": torch.zeros(1, 3, 2, 2)}
    with pytest.raises(ValueError, match=r"metadata 'seed' = 4294967296 does not fit a 32-bit"):
        write_exr(tmp_path / "x.exr", color, {"seed": 2**32})
    with pytest.raises(ValueError, match="metadata key 'compression' is a structural"):
        write_exr(tmp_path / "x.exr", color, {"compression": "none"})
    with pytest.raises(TypeError, match="metadata 'flag' must be str, int or float, got bool"):
        write_exr(tmp_path / "x.exr", color, {"flag": True})
    with pytest.raises(TypeError, match="metadata 'list' must be str, int or float, got list"):
        write_exr(tmp_path / "x.exr", color, {"list": [1, 2]})
    with pytest.raises(ValueError, match="255 bytes"):
        write_exr(tmp_path / "x.exr", color, {"k" * 256: 1})
    assert not (tmp_path / "x.exr").exists()


def test_missing_openexr_gives_clear_import_error(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "OpenEXR", None)  # makes `import OpenEXR` raise ImportError
    with pytest.raises(ImportError, match="`OpenEXR` package"):
        write_exr(tmp_path / "x.exr", {"color": torch.zeros(1, 3, 2, 2)})
    with pytest.raises(ImportError, match="`OpenEXR` package"):
        read_exr(tmp_path / "x.exr")
