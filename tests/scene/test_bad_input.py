"""Property-based bad input: mutated scene files (JSON, TOML, Mitsuba XML) and command lines.

Every case must end in a clear error (exit status 2 with ``torchrt: error: <file>: ...``, or
argparse's usage error) or a correct render (exit status 0 and no non-finite pixels), never
another exception, a hang or an image with NaN. Each test draws few, tiny examples (4x3 pixels,
1 spp) so the whole file stays within the default suite's budget; ``CASES`` counts what ran.
Measured on 2 cores: 139 cases in 8.5 s (``TORCHRT_FUZZ=300``: 1,200 cases in 22-29 s).
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from torchrt.cli import main  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TRIANGLE = ROOT / "scenes" / "meshes" / "skinny_triangle.obj"
CASES: dict[str, int] = {}
#: ``TORCHRT_FUZZ=N`` draws N random examples per test instead of the default suite's fixed few.
SCALE = int(os.environ.get("TORCHRT_FUZZ", "0"))


def _settings(examples: int) -> settings:
    return settings(max_examples=SCALE or examples, deadline=None, derandomize=not SCALE,
                    suppress_health_check=[HealthCheck.too_slow])  # fmt: skip

#: A small valid native scene touching every section: camera, render, named materials, a sphere,
#: an emitting rectangle, a mesh file, a scene-level emitter and an animation track.
BASE: dict[str, Any] = {
    "camera": {"type": "perspective", "fov": 40, "resolution": [4, 3],
               "to_world": [{"lookat": {"origin": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0]}}]},
    "render": {"integrator": "path", "spp": 1, "max_depth": 3},
    "materials": {"red": {"type": "diffuse", "reflectance": [0.8, 0.2, 0.2]}},
    "shapes": [
        {"name": "ball", "type": "sphere", "center": [0, 0, 0], "radius": 1, "material": "red"},
        {"name": "light", "type": "rectangle", "to_world": [{"translate": [0, 3, 0]}],
         "emitter": {"type": "area", "radiance": [5, 5, 5]}},
        {"name": "wedge", "type": "obj", "filename": str(TRIANGLE)},
    ],
    "emitters": [{"type": "constant", "radiance": 0.1}],
    "animation": {"frames": 2, "shapes": {"ball": [{"frame": 0, "to_world": [{"translate": [0, 0, 0]}]},
                                                   {"frame": 1, "to_world": [{"translate": [0.1, 0, 0]}]}]}},
}  # fmt: skip

XML = """<scene version="3.0.0">
    <integrator type="path"><integer name="max_depth" value="3"/></integrator>
    <sensor type="perspective">
        <float name="fov" value="45"/>
        <transform name="to_world"><lookat origin="0, 1, 4" target="0, 0.5, 0" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="4"/><integer name="height" value="3"/></film>
    </sensor>
    <bsdf type="diffuse" id="grey"><rgb name="reflectance" value="0.6, 0.6, 0.6"/></bsdf>
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="-90"/></transform><ref id="grey"/>
    </shape>
    <shape type="sphere"><point name="center" value="0, 0.5, 0"/><float name="radius" value="0.4"/>
        <bsdf type="roughconductor"><float name="alpha" value="0.2"/></bsdf></shape>
    <emitter type="point">
        <point name="position" value="0.8, 2.4, 1.6"/><rgb name="intensity" value="9, 8, 6"/>
    </emitter>
</scene>
"""

TOML = """[camera]
type = "perspective"
fov = 40
resolution = [4, 3]
to_world = [{ lookat = { origin = [0, 0, 5], target = [0, 0, 0], up = [0, 1, 0] } }]

[render]
integrator = "path"
spp = 1

[[shapes]]
type = "sphere"
radius = 1.0
material = { type = "plastic", diffuse_reflectance = [0.5, 0.5, 0.5] }

[[emitters]]
type = "constant"
radiance = 0.5
"""

WEIRD = [None, True, False, "", "nope", 0, -1, 1, 2**31, 10**30, -(10**30), 1e308, -1e308, math.nan, math.inf,
         -math.inf, 1e-300, [], {}, [0, 0], [1, 2, 3, 4], {"type": "nope"}, [[[[[[[[[[[]]]]]]]]]]],
         "missing.obj", "/no/such/file.exr"]  # fmt: skip
VALUES = st.one_of(
    st.sampled_from(WEIRD),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.text(max_size=6),
    st.recursive(st.none() | st.integers(-3, 3), lambda c: st.lists(c, max_size=3) | st.dictionaries(
        st.sampled_from(["type", "x", "to_world"]), c, max_size=2), max_leaves=30),
)


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path of a nested dict/list description (the root excluded)."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else []
    for key, child in items:
        out.append((*prefix, key))
        out.extend(_paths(child, (*prefix, key)))
    return out


PATHS = _paths(BASE)


def _mutate(desc: dict[str, Any], path: tuple, op: str, value: Any) -> dict[str, Any]:
    """``desc`` with the value at ``path`` replaced, deleted, or given an unknown sibling key."""
    desc = copy.deepcopy(desc)
    node = desc
    for key in path[:-1]:
        node = node[key]
    last = path[-1]
    if op == "replace":
        node[last] = value
    elif op == "delete":
        del node[last]
    elif isinstance(node, dict):
        node["unknown_key"] = value
    else:
        node.append(value)
    return desc


def _run(argv: list[str]) -> tuple[int, str]:
    """``torchrt`` with ``argv``: the exit status (argparse's SystemExit included) and stderr."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as stop:
            code = int(stop.code or 0)
    return code, err.getvalue()


def _check_outcome(kind: str, argv: list[str], scene: Path | None) -> None:
    """A clear error naming the file, or a render whose every pixel is finite."""
    code, err = _run(argv)
    outcome = f"{kind} {'rendered' if code == 0 else 'refused'}"
    CASES[outcome] = CASES.get(outcome, 0) + 1
    assert "non-finite values" not in err, err
    if code == 0:
        return
    assert code == 2, err
    if scene is not None and "usage:" not in err:
        # warnings about the file (a newer version, an ignored property) may come first; the error names the file
        errors = [line for line in err.splitlines() if line.startswith("torchrt: error:")]
        assert len(errors) == 1 and errors[0].startswith(f"torchrt: error: {scene}"), err


def _render_argv(scene: Path, out: Path) -> list[str]:
    return ["render", str(scene), "-o", str(out), "--spp", "1", "-q"]


@_settings(40)
@given(path=st.sampled_from(PATHS), op=st.sampled_from(["replace", "delete", "add"]), value=VALUES)
def test_mutated_json_scenes_fail_clearly_or_render(path, op, value):
    desc = _mutate(BASE, path, op, value)
    with tempfile.TemporaryDirectory() as tmp:
        scene = Path(tmp) / "mutated.json"
        scene.write_text(json.dumps(desc, allow_nan=True))
        _check_outcome("json", _render_argv(scene, Path(tmp) / "o.exr"), scene)


@_settings(25)
@given(data=st.data())
def test_truncated_and_garbled_scene_text_fails_clearly(data):
    kind = data.draw(st.sampled_from(["json", "toml", "xml"]))
    text = {"json": json.dumps(BASE), "toml": TOML, "xml": XML}[kind]
    cut = data.draw(st.integers(0, len(text) - 1))
    garble = data.draw(st.sampled_from(["truncate", "insert", "delete"]))
    junk = data.draw(st.text(alphabet='<>/"=[]{},:#x01 \n', min_size=1, max_size=4))
    text = {"truncate": text[:cut], "insert": text[:cut] + junk + text[cut:],
            "delete": text[:cut] + text[cut + 3 :]}[garble]  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        scene = Path(tmp) / f"garbled.{kind}"
        scene.write_text(text)
        _check_outcome(kind, _render_argv(scene, Path(tmp) / "o.exr"), scene)


XML_EDITS = [
    ('type="rectangle"', 'type="teapot"'), ('<ref id="grey"/>', '<ref id="nothing"/>'),
    ('value="0.4"', 'value="-1"'), ('value="0.4"', 'value="nan"'), ('value="0.4"', 'value="1e400"'),
    ('value="4"', 'value="-4"'), ('value="4"', 'value="4.5"'), ('value="4"', 'value="99999999999999999999"'),
    ('name="fov" value="45"', 'name="fov" value="inf"'), ('type="diffuse"', 'type="velvet"'),
    ('<float name="alpha" value="0.2"/>', '<string name="alpha" value="rough"/>'),
    ('type="point"', 'type="envmap"'), ('<emitter type="point">', '<emitter type="area">'),
    ('version="3.0.0"', 'version="9.9.9"'), ('version="3.0.0"', ''),
    ('<shape type="sphere">',
     '<shape type="obj"><string name="filename" value="absent.obj"/></shape><shape type="sphere">'),
    ('<bsdf type="roughconductor">', '<bsdf type="twosided"><bsdf type="twosided"><bsdf type="roughconductor">'),
    ('</bsdf></shape>', '</bsdf></bsdf></bsdf></shape>'),
    ('value="9, 8, 6"', 'value="9, 8"'), ('value="9, 8, 6"', 'value="$power"'), ('<ref id="grey"/>', ''),
    ('<integer name="max_depth" value="3"/>', '<integer name="max_depth" value="0"/>'),
    ('<integer name="max_depth" value="3"/>', '<float name="max_depth" value="3"/>'),
    ('<film type="hdrfilm">', '<film type="hdrfilm"><rfilter type="gaussian"/>'),
]  # fmt: skip


@_settings(len(XML_EDITS) + 10)
@given(edits=st.lists(st.sampled_from(XML_EDITS), min_size=1, max_size=3, unique=True))
def test_edited_mitsuba_xml_fails_clearly_or_renders(edits):
    text = XML
    for old, new in edits:
        text = text.replace(old, new, 1)
    with tempfile.TemporaryDirectory() as tmp:
        scene = Path(tmp) / "edited.xml"
        scene.write_text(text)
        _check_outcome("xml", _render_argv(scene, Path(tmp) / "o.exr"), scene)


FLAGS = {
    "--spp": st.sampled_from(["1", "0", "-3", "x", "1e9", ""]),
    "--resolution": st.sampled_from(["4x3", "0x3", "4x", "x", "-4x3", "99999x99999", "4x3x2", "4.5x3"]),
    "--max-depth": st.sampled_from(["2", "0", "-1", "-2", "abc"]),
    "--rr-depth": st.sampled_from(["1", "0", "q"]),
    "--exposure": st.sampled_from(["1", "nan", "inf", "-1e308", "x"]),
    "--clamp": st.sampled_from(["1", "0", "-1", "nan", "inf"]),
    "--integrator": st.sampled_from(["path", "direct", "ao", "eyelight", "photon"]),
    "--sampler": st.sampled_from(["sobol", "zsobol", "stratified", "magic"]),
    "--light-sampler": st.sampled_from(["bvh", "uniform", "none"]),
    "--strategy": st.sampled_from(["light", "bsdf", "mis", "all"]),
    "--frame": st.sampled_from(["0", "1", "2", "-1", "1.5"]),
    "--seed": st.sampled_from(["0", "-1", "99999999999999999999", "s"]),
    "--set": st.sampled_from(["camera.fov=30", "camera.fov=-1", "render.spp=0", "nokey", "=1", "shapes.0=1",
                              "camera.resolution=[1e9, 1]", "render.max_depth=\"deep\""]),
    "--png-channel": st.sampled_from(["depth", "colour", "variance", "motion"]),
    "--threads": st.sampled_from(["1", "0", "-2"]),
    "--adaptive": st.sampled_from(["quality", "budget", "both"]),
    "--hide-emitters": st.sampled_from(["direct", "specular", "all"]),
    "--frames": st.sampled_from(["0:1", "1:0", "5", "a"]),
}  # fmt: skip


@_settings(40)
@given(data=st.data())
def test_random_command_lines_fail_clearly_or_render(data):
    flags = data.draw(st.lists(st.sampled_from(sorted(FLAGS)), max_size=4, unique=True))
    with tempfile.TemporaryDirectory() as tmp:
        scene = Path(tmp) / "small.json"
        scene.write_text(json.dumps(BASE))
        argv = ["render", str(scene), "--spp", "1", "-q", "--max-spp", "2", "--png", str(Path(tmp) / "p.png")]
        argv += ["-o", str(Path(tmp) / ("frames" if "--frames" in flags else "o.exr"))]
        for flag in flags:
            argv += [flag, data.draw(FLAGS[flag])]
        _check_outcome("cli", argv, None)


def test_report_the_number_of_cases(capsys):
    """Runs last in this file: how many bad-input cases the tests above drew (see the module docstring)."""
    with capsys.disabled():
        print(f"\nbad-input cases: {sum(CASES.values())} ({', '.join(f'{k} {v}' for k, v in sorted(CASES.items()))})")
    assert sum(CASES.values()) == 0 or sum(CASES.values()) >= 20
