"""A scene's cached light and material tables follow its specs: an edited material or emitter renders.

``Scene.cached`` keys the tables on the scene's version and on the entries of ``materials``,
``shape_emitters`` and ``emitters``; a spec's params refuse in-place edits (torchrt.scene.specs.Params).
"""

from __future__ import annotations

import pickle
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from torchrt import render
from torchrt.scene import load_scene
from torchrt.scene.specs import Params, parse_emitter

ROOT = Path(__file__).resolve().parents[2]
KW = {"spp": 2, "integrator": "path", "max_depth": 3, "sampler": "independent", "seed": 3}


def _cornell():
    return load_scene(ROOT / "scenes" / "cornell_box.json", resolution=[12, 9])


def _brighter(spec, key: str, factor: float):
    return replace(spec, params={**spec.params, key: factor * spec.params[key]})


def test_a_replaced_material_renders_without_touch():
    scene = _cornell()
    before = render(scene, **KW)["color"]
    red = next(i for i, m in enumerate(scene.materials) if m.type == "diffuse" and m.params["reflectance"][1] < 0.2)
    scene.materials[red] = _brighter(scene.materials[red], "reflectance", 1.2)
    after = render(scene, **KW)["color"]
    fresh = _cornell()
    fresh.materials[red] = scene.materials[red]
    assert torch.equal(after, render(fresh, **KW)["color"])  # what a scene built with that material renders
    assert float((after - before).abs().max()) > 1e-3


def test_a_replaced_emitter_and_a_new_environment_render_without_touch():
    scene = _cornell()
    before = render(scene, **KW)["color"]
    light = next(i for i, e in enumerate(scene.shape_emitters) if e is not None)
    scene.shape_emitters[light] = _brighter(scene.shape_emitters[light], "radiance", 2.0)
    torch.testing.assert_close(render(scene, **KW)["color"], 2 * before, rtol=1e-5, atol=1e-6)  # linear in the light
    scene.emitters.append(parse_emitter({"type": "constant", "radiance": 0.5}, "sky"))
    fresh = _cornell()
    fresh.shape_emitters[light] = scene.shape_emitters[light]
    fresh.emitters = [scene.emitters[-1]]
    assert torch.equal(render(scene, **KW)["color"], render(fresh, **KW)["color"])


def test_an_unchanged_scene_keeps_its_tables():
    scene = _cornell()
    render(scene, **KW)
    tables = dict(scene._cache)
    render(scene, **KW)
    assert scene._cache.keys() == tables.keys() and all(scene._cache[k] is v for k, v in tables.items())


def test_params_refuse_in_place_edits_and_survive_copies():
    scene = _cornell()
    spec = scene.materials[0]
    assert isinstance(spec.params, Params)
    with pytest.raises(TypeError, match=r"read-only; make a new spec \(dataclasses.replace"):
        spec.params["reflectance"] = torch.ones(3)
    for edit in (lambda p: p.update(x=1), lambda p: p.pop("reflectance"), lambda p: p.clear(),
                 lambda p: p.setdefault("x", 1), lambda p: p.__delitem__("reflectance")):  # fmt: skip
        with pytest.raises(TypeError):
            edit(spec.params)
    back = pickle.loads(pickle.dumps(spec))
    assert isinstance(back.params, Params) and torch.equal(back.params["reflectance"], spec.params["reflectance"])


def test_a_tensor_edited_in_place_renders_after_touch():
    scene = _cornell()
    before = render(scene, **KW)["color"]
    light = next(e for e in scene.shape_emitters if e is not None)
    light.params["radiance"].mul_(2.0)  # not seen by the cache: touch() says so
    scene.touch()
    torch.testing.assert_close(render(scene, **KW)["color"], 2 * before, rtol=1e-5, atol=1e-6)

