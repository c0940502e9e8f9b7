"""Each render default is decided once (torchrt.scene.defaults) and every layer that needs it agrees."""

from __future__ import annotations

import json

from torchrt.cli import main
from torchrt.integrators import get_integrator
from torchrt.integrators.path import PathOptions
from torchrt.io.exr import read_exr_metadata
from torchrt.scene import Scene, load_scene
from torchrt.scene.defaults import DEFAULT_MAX_DEPTH, DEFAULT_SPP
from torchrt.scene.mitsuba.tables import DEFAULT_SAMPLE_COUNT

BARE = {"camera": {"type": "perspective", "resolution": [4, 3],
                   "to_world": [{"lookat": {"origin": [0, 0, -3], "target": [0, 0, 0], "up": [0, 1, 0]}}]},
        "shapes": [{"type": "sphere", "radius": 1.0}]}  # fmt: skip


def test_the_values_and_why():
    # One spp default for every format: Mitsuba's sample_count, which an XML scene without one gets.
    assert DEFAULT_SPP == DEFAULT_SAMPLE_COUNT == 4
    assert DEFAULT_MAX_DEPTH == 8


def test_a_scene_file_without_render_options_gets_the_defaults():
    opts = load_scene(BARE).render_options
    assert (opts["spp"], opts["max_depth"]) == (DEFAULT_SPP, DEFAULT_MAX_DEPTH)


def test_the_path_integrator_falls_back_to_the_same_depth():
    scene = Scene()  # built in code: no render options
    scene.add_sphere([0.0, 0.0, 0.0], 1.0)
    options = get_integrator("path").prepare(scene, {}, 1, False).options
    assert options.max_depth == PathOptions().max_depth == DEFAULT_MAX_DEPTH


def test_the_command_line_uses_the_same_defaults(tmp_path):
    scene = tmp_path / "bare.json"
    scene.write_text(json.dumps(BARE))
    exr = tmp_path / "bare.exr"
    assert main(["render", str(scene), "--integrator", "path", "-q", "-o", str(exr)]) == 0
    meta = read_exr_metadata(exr)
    assert (meta["spp"], meta["max_depth"]) == (DEFAULT_SPP, DEFAULT_MAX_DEPTH)
    # a mesh file has no render options at all: the command line's fallback is the same number
    mesh = tmp_path / "tri.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    out = tmp_path / "tri.exr"
    assert main(["render", str(mesh), "--integrator", "path", "--resolution", "4x3", "-q", "-o", str(out)]) == 0
    meta = read_exr_metadata(out)
    assert (meta["spp"], meta["max_depth"]) == (DEFAULT_SPP, DEFAULT_MAX_DEPTH)
