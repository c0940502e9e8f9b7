"""``load_scene``: the native scene format (dict, .json, .toml) and Mitsuba 3 XML, into a Scene.

The format is documented in docs/scene-format.md. Every error is a :class:`SceneError` whose
message starts with the file and the key path (``cornell.json: shapes[3].material.type: ...``).
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import tomllib
import warnings
from pathlib import Path
from typing import Any

import torch

from torchrt.camera.orthographic import OrthographicCamera
from torchrt.camera.perspective import PerspectiveCamera
from torchrt.geometry.normals import angle_weighted_normals
from torchrt.io.meshes import read_mesh
from torchrt.sampling.samplers import MITSUBA_SAMPLERS
from torchrt.scene.defaults import DEFAULT_MAX_DEPTH, DEFAULT_SPP
from torchrt.scene.scene import Scene, SceneError
from torchrt.scene.specs import EmitterSpec, MaterialSpec, SpecError, TextureSpec, parse_emitter, parse_material
from torchrt.scene.transforms import TransformError, interpolate_transform, parse_transform

__all__ = ["INTEGRATOR_NAMES", "SAMPLER_NAMES", "SHAPE_TYPES", "check_device", "load_scene"]

MESH_TYPES = ("obj", "ply", "stl", "gltf", "glb", "off", "mesh")
SHAPE_TYPES = (*MESH_TYPES, "sphere", "rectangle", "cube", "disk")
CAMERA_TYPES = ("perspective", "thinlens", "orthographic")
#: Names a scene may ask for; torchrt.render says which of them exist in this version.
INTEGRATOR_NAMES = ("path", "direct", "ao", "gbuffer", "eyelight")
SAMPLER_NAMES = (
    "independent",
    "stratified",
    "halton",
    "sobol",
    "pmj02",
    "zsobol",
    "ldsampler",
    "multijitter",
    "orthogonal",
)
#: Shortcut overrides of load_scene and their key paths.
SHORTCUTS = {
    "spp": "render.spp",
    "max_depth": "render.max_depth",
    "integrator": "render.integrator",
    "sampler": "render.sampler",
    "seed": "render.seed",
    "resolution": "camera.resolution",
    "fov": "camera.fov",
}
DEFAULT_MATERIAL = {"type": "diffuse", "reflectance": 0.5}
#: Largest world-space coordinate magnitude: geometry is float32, whose squares overflow near 1.8e19
#: (a sphere centred at 1e30 made every light's power infinite).
MAX_COORDINATE = 1e12
#: Largest camera width or height (a 65536-pixel side; whether the film fits memory is checked at render time).
MAX_RESOLUTION = 1 << 16
#: The material of an emitting shape that names none: black diffuse, as Mitsuba 3 gives it (a
#: light shows exactly its radiance and reflects no other light).
DEFAULT_EMITTER_MATERIAL = {"type": "diffuse", "reflectance": 0.0}


def check_device(device: torch.device | str, what: str = "scene") -> torch.device:
    """``device`` as a torch device that this process can allocate on, or a SceneError naming it.

    Example:
        >>> check_device("cpu")
        device(type='cpu')
    """
    try:
        dev = torch.device(device)
        torch.empty(1, device=dev)
    except (RuntimeError, AssertionError, TypeError) as err:
        raise SceneError(f"{what}: device {str(device)!r} is not usable here ({err})") from None
    return dev


def _fail(src: str, path: str, msg: str) -> SceneError:
    return SceneError(f"{src}: {path}: {msg}" if path else f"{src}: {msg}")


def _read(path: Path, overrides: dict[str, Any]) -> dict[str, Any]:
    if not path.is_file():
        raise SceneError(f"{path}: scene file not found")
    suffix = path.suffix.lower()
    text = path.read_text()
    if suffix == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise SceneError(f"{path}: malformed JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}") from None
    if suffix == ".toml":
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SceneError(f"{path}: malformed TOML: {exc}") from None
    if suffix == ".xml":
        from torchrt.scene.mitsuba import MitsubaError, mitsuba_to_dict

        defaults = {k: str(overrides.pop(k)) for k in list(overrides) if k not in SHORTCUTS and "." not in k}
        try:
            return mitsuba_to_dict(path, **defaults)
        except MitsubaError as exc:
            raise SceneError(str(exc)) from None
    raise SceneError(f"{path}: unknown scene file type {suffix!r}; torchrt reads .json, .toml and .xml (Mitsuba 3)")


def _apply_overrides(desc: dict[str, Any], overrides: dict[str, Any], src: str) -> None:
    for key, value in overrides.items():
        path = SHORTCUTS.get(key, key)
        if "." not in path:
            raise _fail(
                src, key, f"unknown override; use a key path such as 'camera.fov' or one of {', '.join(SHORTCUTS)}"
            )
        node = desc
        parts = path.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise _fail(src, path, "cannot override inside a non-table value")
        node[parts[-1]] = list(value) if isinstance(value, tuple) else value


def _keys(d: Any, allowed: set[str], src: str, path: str, required: tuple[str, ...] = ()) -> dict[str, Any]:
    if not isinstance(d, dict):
        raise _fail(src, path, f"expected a table (dict), got {type(d).__name__}")
    extra = sorted(set(d) - allowed)
    if extra:
        raise _fail(
            src, f"{path}.{extra[0]}" if path else extra[0], f"unknown key; allowed: {', '.join(sorted(allowed))}"
        )
    for r in required:
        if r not in d:
            raise _fail(src, f"{path}.{r}" if path else r, "missing required key")
    return d


def _int(x: Any, src: str, path: str, lo: int, hi: int | None = None) -> int:
    if isinstance(x, bool) or not isinstance(x, int) or x < lo or (hi is not None and x > hi):
        bounds = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"
        raise _fail(src, path, f"expected an integer {bounds}, got {x!r}")
    return x


def _num(x: Any, src: str, path: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x) or not lo <= x <= hi:
        raise _fail(src, path, f"expected a finite number in [{lo}, {hi}], got {x!r}")
    return float(x)


def _check_extent(x: torch.Tensor, src: str, path: str) -> None:
    """Refuse world-space geometry that float32 cannot hold: non-finite or beyond :data:`MAX_COORDINATE`."""
    big = float(x.abs().max()) if x.numel() else 0.0
    if not math.isfinite(big) or big > MAX_COORDINATE:
        raise _fail(src, path, f"world-space coordinates reach {big:.3g}; torchrt needs them within {MAX_COORDINATE:g}")


def _transform(x: Any, src: str, path: str) -> torch.Tensor:
    try:
        return parse_transform(x, path)
    except TransformError as exc:
        raise SceneError(f"{src}: {exc}") from None


def _camera(d: Any, src: str) -> PerspectiveCamera | OrthographicCamera:
    kind = d.get("type") if isinstance(d, dict) else None
    allowed = {"type", "resolution", "to_world"} | (
        {"near_clip"} if kind == "orthographic" else {"fov", "fov_axis", "lens_radius", "focus_distance"}
    )
    d = _keys(d, allowed, src, "camera", ("type",))
    if d["type"] not in CAMERA_TYPES:
        raise _fail(src, "camera.type", f"unknown camera {d['type']!r}; known: {', '.join(CAMERA_TYPES)}")
    res = d.get("resolution", [512, 512])
    if not isinstance(res, list) or len(res) != 2:
        raise _fail(src, "camera.resolution", f"expected [width, height], got {res!r}")
    width, height = (_int(v, src, f"camera.resolution[{i}]", 1, MAX_RESOLUTION) for i, v in enumerate(res))
    if d["type"] == "orthographic":
        m = _transform(d.get("to_world", [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), src,
                       "camera.to_world")  # fmt: skip
        near = _num(d.get("near_clip", 0.01), src, "camera.near_clip", 0.0)
        return OrthographicCamera(m, width, height, near_clip=near)
    fov = _num(d.get("fov", 40.0), src, "camera.fov", 1e-3, 179.0)
    axis = d.get("fov_axis", "x")
    if axis not in ("x", "y"):
        raise _fail(src, "camera.fov_axis", f"{axis!r} is not one of x, y")
    m = _transform(d.get("to_world", [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), src, "camera.to_world")
    lens = _num(d.get("lens_radius", 0.0), src, "camera.lens_radius", 0.0)
    focus = _num(d.get("focus_distance", 1.0), src, "camera.focus_distance", 1e-9)
    return PerspectiveCamera(m, fov, width, height, fov_axis=axis, lens_radius=lens, focus_distance=focus)


def _render_options(d: Any, src: str) -> dict[str, Any]:
    d = _keys(d, {"integrator", "spp", "max_depth", "sampler", "seed", "rr_depth", "hide_emitters"}, src, "render")
    out = {
        "integrator": d.get("integrator", "path"),
        "spp": _int(d.get("spp", DEFAULT_SPP), src, "render.spp", 1),
        "max_depth": d.get("max_depth", DEFAULT_MAX_DEPTH),
        "sampler": d.get("sampler"),
        "seed": _int(d.get("seed", 0), src, "render.seed", 0),
    }
    if out["integrator"] not in INTEGRATOR_NAMES:
        raise _fail(
            src, "render.integrator", f"unknown integrator {out['integrator']!r}; known: {', '.join(INTEGRATOR_NAMES)}"
        )
    if out["sampler"] is None:
        del out["sampler"]  # torchrt.render's default
    elif out["sampler"] not in SAMPLER_NAMES:
        raise _fail(src, "render.sampler", f"unknown sampler {out['sampler']!r}; known: {', '.join(SAMPLER_NAMES)}")
    elif out["sampler"] in MITSUBA_SAMPLERS:
        mapped, why = MITSUBA_SAMPLERS[out["sampler"]]
        if why is not None:
            warnings.warn(
                f"{src}: render.sampler: Mitsuba's {out['sampler']!r} sampler is rendered with torchrt's "
                f"{mapped!r} ({why})",
                stacklevel=3,
            )
        out["sampler"] = mapped
    md = out["max_depth"]
    if isinstance(md, bool) or not isinstance(md, int) or (md < 1 and md != -1):
        raise _fail(src, "render.max_depth", f"expected an integer >= 1 or -1 (unbounded), got {md!r}")
    if "rr_depth" in d:
        out["rr_depth"] = _int(d["rr_depth"], src, "render.rr_depth", 1)
    if "hide_emitters" in d:
        if not isinstance(d["hide_emitters"], bool):
            raise _fail(src, "render.hide_emitters", f"expected true or false, got {d['hide_emitters']!r}")
        out["hide_emitters"] = d["hide_emitters"]
    return out


class _Animation:
    """Keyframed ``to_world`` tracks: the camera's (which replaces its ``to_world``) and shapes' by name.

    A shape's animated transform is applied on top of its own ``to_world``.
    """

    def __init__(self, d: Any, src: str) -> None:
        d = _keys(d, {"frames", "camera", "shapes"}, src, "animation", ("frames",))
        self.frames = _int(d["frames"], src, "animation.frames", 1)
        self.camera = self._track(d.get("camera"), src, "animation.camera") if "camera" in d else None
        shapes = d.get("shapes", {})
        if not isinstance(shapes, dict):
            raise _fail(src, "animation.shapes", "expected a table from shape name to a list of keys")
        self.shapes = {name: self._track(keys, src, f"animation.shapes.{name}") for name, keys in shapes.items()}

    def _track(self, keys: Any, src: str, path: str) -> list[tuple[int, torch.Tensor]]:
        if not isinstance(keys, list) or not keys:
            raise _fail(src, path, "expected a non-empty list of {frame, to_world} keys")
        track = []
        for i, key in enumerate(keys):
            k = _keys(key, {"frame", "to_world"}, src, f"{path}[{i}]", ("frame", "to_world"))
            frame = _int(k["frame"], src, f"{path}[{i}].frame", 0)
            if frame >= self.frames:
                raise _fail(src, f"{path}[{i}].frame", f"must be < animation.frames ({self.frames}), got {frame}")
            track.append((frame, _transform(k["to_world"], src, f"{path}[{i}].to_world")))
        frames = [f for f, _ in track]
        if frames != sorted(set(frames)):
            raise _fail(src, path, f"key frames must increase strictly, got {frames}")
        return track

    @staticmethod
    def at(track: list[tuple[int, torch.Tensor]], frame: float) -> torch.Tensor:
        """The track's transform at ``frame``: held before the first and after the last key."""
        if frame <= track[0][0]:
            return track[0][1]
        for (f0, m0), (f1, m1) in itertools.pairwise(track):
            if frame <= f1:
                return interpolate_transform(m0, m1, (frame - f0) / (f1 - f0))
        return track[-1][1]


def _rectangle() -> tuple[torch.Tensor, torch.Tensor]:
    v = torch.tensor([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=torch.float64)
    return v, torch.tensor([[0, 1, 2], [0, 2, 3]])


def _cube() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Mitsuba 3's cube: 6 faces of 4 vertices each, every face mapped onto ``[0, 1]^2`` in uv.

    Face ``s`` has outward normal ``-y, +y, +x, +z, -x, -z`` for ``s = 0..5``; its corners are
    the cube corners ``(+-1, +-1, +-1)`` (bit ``k`` of the corner index is axis ``k``'s sign)
    listed below, with uv ``(0,1), (1,1), (1,0), (0,0)``; its triangles are ``(0,1,2)`` and ``(3,0,2)``.
    """
    corners = torch.tensor([[1.0 if c & 1 else -1.0, 1.0 if c & 2 else -1.0, 1.0 if c & 4 else -1.0]
                            for c in range(8)], dtype=torch.float64)  # fmt: skip
    index = torch.tensor([1, 5, 4, 0, 3, 2, 6, 7, 1, 3, 7, 5, 5, 7, 6, 4, 4, 6, 2, 0, 3, 1, 0, 2])
    uv = torch.tensor([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]], dtype=torch.float64).repeat(6, 1)
    base = 4 * torch.arange(6)[:, None]
    faces = torch.cat([base + torch.tensor([0, 1, 2]), base + torch.tensor([3, 0, 2])], 1).reshape(12, 3)
    return corners[index], faces, uv


def _disk(segments: int) -> tuple[torch.Tensor, torch.Tensor]:
    phi = torch.arange(segments, dtype=torch.float64) * (2 * math.pi / segments)
    ring = torch.stack([torch.cos(phi), torch.sin(phi), torch.zeros_like(phi)], 1)
    v = torch.cat([torch.zeros(1, 3, dtype=torch.float64), ring])
    i = torch.arange(segments)
    return v, torch.stack([torch.zeros_like(i), 1 + i, 1 + (i + 1) % segments], 1)


#: File suffixes whose texture coordinates Mitsuba 3 turns upside down (``v -> 1 - v``) unless
#: ``flip_tex_coords`` is false: OBJ's (its ``obj`` plugin), not PLY's (``ply``).
FLIP_TEX_COORDS_SUFFIXES = (".obj",)


def _mesh_file(
    d: dict[str, Any], src: str, path: str, base: Path
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
    """A mesh file's vertices, faces, vertex normals (None: face normals) and vertex uv (None: none in the file).

    :func:`torchrt.io.meshes.read_mesh` reads it (OBJ with numpy as Mitsuba 3 does, PLY through trimesh).
    """
    if "filename" not in d or not isinstance(d["filename"], str):
        raise _fail(src, f"{path}.filename", "a mesh shape needs a filename")
    file = Path(d["filename"])
    file = file if file.is_absolute() else base / file
    if not file.is_file():
        raise _fail(src, f"{path}.filename", f"mesh file not found: {file}")
    try:
        arrays = read_mesh(file)
    except ValueError as exc:  # torchrt.io.obj.ObjError included
        raise _fail(src, f"{path}.filename", str(exc)) from None
    v = torch.as_tensor(arrays.vertices, dtype=torch.float64)
    if not bool(torch.isfinite(v).all()):
        raise _fail(src, f"{path}.filename", f"{file} has non-finite vertex coordinates")
    faces = torch.as_tensor(arrays.faces, dtype=torch.int64)
    normals = None
    if not d.get("face_normals", False):
        # The file's vertex normals, or (where it has none) smooth ones made as Mitsuba 3 makes them.
        given = arrays.normals
        normals = torch.as_tensor(given, dtype=torch.float64) if given is not None else angle_weighted_normals(v, faces)
        if not bool(torch.isfinite(normals).all()):
            raise _fail(src, f"{path}.filename", f"{file} has non-finite vertex normals")
    uv = None
    if arrays.uv is not None and len(arrays.uv) == len(v):
        uv = torch.as_tensor(arrays.uv, dtype=torch.float64)
        if not bool(torch.isfinite(uv).all()):
            raise _fail(src, f"{path}.filename", f"{file} has non-finite texture coordinates")
        flip = d.get("flip_tex_coords", file.suffix.lower() in FLIP_TEX_COORDS_SUFFIXES)
        if not isinstance(flip, bool):
            raise _fail(src, f"{path}.flip_tex_coords", f"expected true or false, got {flip!r}")
        if flip:
            uv = torch.stack([uv[:, 0], 1 - uv[:, 1]], 1)
    return v, faces, normals, uv


def _material(x: Any, materials: dict[str, MaterialSpec], src: str, path: str, base: Path) -> MaterialSpec:
    if isinstance(x, str):
        if x not in materials:
            known = ", ".join(sorted(materials)) or "none defined"
            raise _fail(src, path, f"unknown material name {x!r}; defined materials: {known}")
        return materials[x]
    try:
        spec = parse_material(x, path)
    except SpecError as exc:
        raise SceneError(f"{src}: {exc}") from None
    _load_bitmaps(spec, src, path, base)
    return spec


def _load_bitmaps(spec: MaterialSpec, src: str, path: str, base: Path) -> None:
    """Read the pixels of a material's bitmap textures (file relative to the scene's folder).

    8-bit images are sRGB-decoded unless the texture is ``raw``, as Mitsuba 3 does; reflectances
    must lie in [0, 1].
    """
    from torchrt.io.images import read_image, srgb_to_linear

    inner = spec.params.get("bsdf") if spec.type == "twosided" else None
    if isinstance(inner, MaterialSpec):
        _load_bitmaps(inner, src, f"{path}.bsdf", base)
    for name, tex in spec.params.items():
        if not isinstance(tex, TextureSpec) or tex.type != "bitmap" or "data" in tex.params:
            continue
        file = Path(tex.params["filename"])
        file = file if file.is_absolute() else base / file
        where = f"{path}.{name}.filename"
        try:
            pixels, eight_bit = read_image(file)
        except (FileNotFoundError, ValueError, ImportError) as exc:
            raise _fail(src, where, str(exc)) from None
        if eight_bit and not tex.params["raw"]:
            pixels = srgb_to_linear(pixels)
        if not bool(torch.isfinite(pixels).all()) or float(pixels.min()) < 0 or float(pixels.max()) > 1:
            raise _fail(src, where, f"{file}: a reflectance texture's values must lie in [0, 1]")
        tex.params._fill(filename=str(file), data=pixels)


def _add_shape(
    scene: Scene,
    d: Any,
    i: int,
    materials: dict[str, MaterialSpec],
    src: str,
    base: Path,
    anim: _Animation | None,
    frame: int,
) -> None:
    path = f"shapes[{i}]"
    if not isinstance(d, dict) or "type" not in d:
        raise _fail(src, path, f"a shape is a table with a 'type' (one of {', '.join(SHAPE_TYPES)})")
    kind = d["type"]
    if not isinstance(kind, str) or kind not in SHAPE_TYPES:
        raise _fail(src, f"{path}.type", f"unknown shape {kind!r}; known: {', '.join(SHAPE_TYPES)}")
    common = {"type", "to_world", "material", "emitter", "name"}
    extra = {
        "sphere": {"center", "radius"},
        "disk": {"segments"},
        "rectangle": set(),
        "cube": set(),
    }.get(kind, {"filename", "face_normals", "flip_tex_coords"})
    _keys(d, common | extra, src, path)
    m = _transform(d.get("to_world", [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), src, f"{path}.to_world")
    name = d.get("name", f"{kind} {i}")
    if not isinstance(name, str):
        raise _fail(src, f"{path}.name", f"expected a string, got {name!r}")
    prev_from_current = torch.eye(4, dtype=torch.float64)
    if anim is not None and name in anim.shapes:
        track = anim.shapes[name]
        now, before = _Animation.at(track, frame), _Animation.at(track, max(frame - 1, 0))
        prev_from_current = before @ torch.linalg.inv(now)
        m = now @ m
    scene.prev_from_current.append(prev_from_current)
    default = DEFAULT_EMITTER_MATERIAL if "emitter" in d else DEFAULT_MATERIAL
    mat = _material(d.get("material", default), materials, src, f"{path}.material", base)
    emitter = None
    if "emitter" in d:
        try:
            emitter = parse_emitter(d["emitter"], f"{path}.emitter", allowed=("area",))
        except SpecError as exc:
            raise SceneError(f"{src}: {exc}") from None
    if kind == "sphere":
        c = d.get("center", [0.0, 0.0, 0.0])
        if not isinstance(c, list) or len(c) != 3:
            raise _fail(src, f"{path}.center", f"expected [x, y, z], got {c!r}")
        center = torch.tensor([_num(v, src, f"{path}.center") for v in c] + [1.0], dtype=torch.float64)
        radius = _num(d.get("radius", 1.0), src, f"{path}.radius", 0.0)
        lin = m[:3, :3]
        s = torch.linalg.svdvals(lin)
        if float(s.max() - s.min()) > 1e-9 * float(s.max()):
            raise _fail(src, f"{path}.to_world", "a sphere's transform may only rotate, translate and scale uniformly")
        if radius <= 0:
            raise _fail(src, f"{path}.radius", f"must be > 0, got {radius}")
        to_local = (lin / float(s[0])).T  # uv is measured in to_world's frame, as in Mitsuba 3
        world_center, world_radius = (m @ center)[:3], radius * float(s[0])
        _check_extent(torch.cat([world_center.abs() + world_radius, torch.tensor([world_radius])]), src, path)
        scene.add_sphere(world_center, world_radius, name=name, material=mat, emitter=emitter, to_local=to_local)
    else:
        normals, uv, polar = None, None, False
        if kind in MESH_TYPES:
            v, f, normals, uv = _mesh_file(d, src, path, base)
        elif kind == "rectangle":
            v, f = _rectangle()
            uv = (v[:, :2] + 1) / 2  # Mitsuba's rectangle: uv = (local xy + 1) / 2
        elif kind == "cube":
            v, f, uv = _cube()
        else:
            v, f = _disk(_int(d.get("segments", 64), src, f"{path}.segments", 3))
            uv, polar = v[:, :2].clone(), True  # Mitsuba's disk: uv = (r, phi / 2 pi) of local xy
        v = v @ m[:3, :3].T + m[:3, 3]
        _check_extent(v, src, path)
        if normals is not None:
            normals = normals @ torch.linalg.inv(m[:3, :3])  # inverse transpose, applied to row vectors
        scene.add_mesh(v, f, normals, name=name, material=mat, emitter=emitter, uv=uv, polar_uv=polar)


def load_scene(
    source: str | Path | dict[str, Any], frame: int = 0, device: torch.device | str = "cpu", **overrides: Any
) -> Scene:
    """Load a scene from a dict, a .json or .toml file (native format) or a Mitsuba 3 .xml file.

    Args:
        source: a path, or a dict in the native format (paths in it are relative to the current folder).
        device: where the scene's tensors live (``"cpu"``, ``"cuda"``, ...): geometry, lights,
            materials and renders; refused with a clear error when torch cannot use it.
        frame: the animation frame to build (camera and shapes at that frame; the previous frame's
            transforms are kept for motion vectors).
        **overrides: values replacing those of the description before validation: shortcuts
            (``spp``, ``max_depth``, ``integrator``, ``sampler``, ``seed``, ``resolution``, ``fov``) or
            key paths (``**{"camera.fov": 30}``); for .xml files other names set Mitsuba ``$defaults``.

    Returns:
        A :class:`~torchrt.scene.Scene` with ``camera``, ``render_options``, ``materials`` (one per
        shape), ``shape_emitters`` (an area :class:`EmitterSpec` or None per shape), ``emitters``
        (the scene-level ones), ``frames`` (1 without animation), ``frame``, ``prev_from_current``
        (per shape, (4,4) from this frame's to the previous frame's world position) and ``source``.

    Raises:
        SceneError: naming the file, the key path and what is allowed.

    Example:
        >>> scene = load_scene({"camera": {"type": "perspective"}, "shapes": [{"type": "sphere"}]}, spp=4)
        >>> scene.render_options["spp"], scene.num_spheres
        (4, 1)
    """
    overrides = dict(overrides)
    if isinstance(source, dict):
        desc, src, base = copy.deepcopy(source), "<dict>", Path.cwd()
    else:
        path = Path(source)
        desc, src, base = _read(path, overrides), str(path), path.resolve().parent
    if not isinstance(desc, dict):
        raise SceneError(f"{src}: the top level must be a table (dict)")
    _apply_overrides(desc, overrides, src)
    _keys(desc, {"camera", "render", "materials", "shapes", "emitters", "animation"}, src, "")
    anim = _Animation(desc["animation"], src) if "animation" in desc else None
    frames = anim.frames if anim is not None else 1
    if isinstance(frame, bool) or not isinstance(frame, int) or not 0 <= frame < frames:
        raise _fail(src, "frame", f"must be an integer in [0, {frames}), got {frame!r}")
    scene = Scene(device=check_device(device, src))
    scene.source = src
    scene.frames, scene.frame = frames, frame
    scene.prev_from_current = []
    scene.camera = _camera(desc.get("camera", {"type": "perspective"}), src)
    if anim is not None and anim.camera is not None:
        scene.camera.world_from_camera = _Animation.at(anim.camera, frame)
        scene.camera.prev_world_from_camera = _Animation.at(anim.camera, max(frame - 1, 0))
    scene.render_options = _render_options(desc.get("render", {}), src)
    materials: dict[str, MaterialSpec] = {}
    table = desc.get("materials", {})
    if not isinstance(table, dict):
        raise _fail(src, "materials", "expected a table of named materials")
    for name, m in table.items():
        materials[name] = _material(m, materials, src, f"materials.{name}", base)
    shapes = desc.get("shapes", [])
    if not isinstance(shapes, list):
        raise _fail(src, "shapes", "expected a list of shapes")
    names = {s["name"] for s in shapes if isinstance(s, dict) and isinstance(s.get("name"), str)}
    if anim is not None:
        for name in anim.shapes:
            if name not in names:
                raise _fail(
                    src, f"animation.shapes.{name}", f"no shape has this name; shapes: {', '.join(map(str, names))}"
                )
    for i, s in enumerate(shapes):
        _add_shape(scene, s, i, materials, src, base, anim, frame)
    emitters: list[EmitterSpec] = []
    lights = desc.get("emitters", [])
    if not isinstance(lights, list):
        raise _fail(src, "emitters", "expected a list of emitters")
    for i, e in enumerate(lights):
        try:
            spec = parse_emitter(e, f"emitters[{i}]")
        except SpecError as exc:
            raise SceneError(f"{src}: {exc}") from None
        if spec.type == "envmap":
            file = Path(spec.params["filename"])
            file = file if file.is_absolute() else base / file
            if not file.is_file():
                raise _fail(src, f"emitters[{i}].filename", f"environment map not found: {file}")
            spec.params._fill(filename=str(file))
            if spec.params["to_world"] is not None:
                spec.params._fill(to_world=_transform(spec.params["to_world"], src, f"emitters[{i}].to_world"))
        emitters.append(spec)
    scene.emitters = emitters
    if not shapes and not emitters:
        warnings.warn(f"{src}: the scene has no shapes and no emitters", stacklevel=2)
    return scene
