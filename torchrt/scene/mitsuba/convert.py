"""The ``<scene>`` element: its version, and its children converted in document order.

``mitsuba_to_dict`` parses the file (``torchrt/scene/mitsuba/parse.py``) and walks the scene: the first
``<sensor>`` becomes the camera, ``<integrator>`` the render settings, top-level ``<bsdf>`` elements the
material table, and ``<shape>`` and ``<emitter>`` elements the shape and emitter lists. A scene without
an ``<integrator>`` or ``<sampler>`` gets Mitsuba's (``path`` with ``max_depth`` -1, ``independent``
with 4 samples).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from torchrt.scene.mitsuba.bsdfs import bsdf, material_name, texture
from torchrt.scene.mitsuba.context import Context
from torchrt.scene.mitsuba.emitters import emitter
from torchrt.scene.mitsuba.errors import names
from torchrt.scene.mitsuba.integrator import integrator
from torchrt.scene.mitsuba.parse import Node, Parser, default_str
from torchrt.scene.mitsuba.sensor import sensor
from torchrt.scene.mitsuba.shapes import shape
from torchrt.scene.mitsuba.tables import DEFAULT_INTEGRATOR, DEFAULT_SAMPLER, SCENE_CHILDREN, TOP_EMITTERS

__all__ = ["mitsuba_to_dict", "scene"]


def scene(ctx: Context, root: Node) -> dict[str, Any]:
    """The native scene dict of the root element ``root``, which must be a ``<scene>``.

    Versions 2.x and 3.x are read; a newer one, or none (read as 3.0.0), warns.
    """
    if root.tag != "scene":
        raise ctx.error(root, 'the root element must be <scene version="3.0.0">')
    ctx.check_attrs(root, ("version",))
    version = root.attrs.get("version")
    if version is None:
        ctx.warn(root, 'the scene has no version attribute; reading it as version="3.0.0"')
    else:
        match = re.fullmatch(r"(\d+)\.(\d+)\.(\d+)", version.strip())
        if match is None:
            raise ctx.error(root, f'version="{version}" is not of the form "3.0.0"')
        if int(match.group(1)) < 2:
            raise ctx.error(
                root,
                f'version="{version}" is a Mitsuba 0.x scene (camelCase names); supported: versions 2.x and 3.x '
                "(upgrade the file with Mitsuba 3)",
            )
        if int(match.group(1)) > 3:
            ctx.warn(root, f'version="{version}" is newer than 3.x; reading it as 3.x')
    stack = [root]
    while stack:
        node = stack.pop()
        if "id" in node.attrs:
            ctx.all_ids.add(node.attrs["id"])
        stack.extend(node.children)

    for child in root.children:
        if child.tag == "default":
            continue
        if child.tag == "sensor":
            if ctx.camera is not None:
                ctx.warn(child, "only the first sensor is used")
                continue
            ctx.camera = sensor(ctx, child)
        elif child.tag == "integrator":
            integrator(ctx, child)
        elif child.tag == "bsdf":
            value = bsdf(ctx, child)
            ctx.materials[material_name(ctx, child)] = value
        elif child.tag == "shape":
            ctx.shapes.append(shape(ctx, child))
        elif child.tag == "emitter":
            ctx.emitters.append(emitter(ctx, child, TOP_EMITTERS))
        elif child.tag == "texture":
            if "id" not in child.attrs:
                raise ctx.error(child, "a texture at the scene level needs an id (a bsdf refers to it with <ref>)")
            texture(ctx, child)
        else:
            raise ctx.error(child, f"unsupported element at the scene level; supported: {names(SCENE_CHILDREN)}")

    render = dict(DEFAULT_INTEGRATOR) if ctx.integrator_node is None else {}
    if not ctx.sampler_seen:
        render.update(DEFAULT_SAMPLER)
    render.update(ctx.render)
    out: dict[str, Any] = {}
    if ctx.camera is not None:
        out["camera"] = ctx.camera
    out["render"] = render
    out["materials"] = ctx.materials
    out["shapes"] = ctx.shapes
    out["emitters"] = ctx.emitters
    return out


def mitsuba_to_dict(path: str | Path, **defaults: str) -> dict[str, Any]:
    """Translates a Mitsuba 3 scene XML file into torchrt's native scene dict.

    Args:
        path: the ``.xml`` file. Relative ``filename`` values inside it are resolved against its
            folder and written out as absolute paths.
        **defaults: values for the scene's ``$name`` parameters; they override the file's
            ``<default name=... value=.../>`` (like ``mitsuba.load_file(path, spp=64)``). Numbers
            and booleans are written the way Mitsuba reads them.

    Returns:
        The scene dict of ``docs/scene-format.md`` with keys ``camera`` (when the file has a
        sensor), ``render``, ``materials``, ``shapes`` and ``emitters``.

    Raises:
        MitsubaError: the XML is malformed, uses an element, plugin type or property outside
            the supported subset, or has a bad value; the message names the file, the line, the
            element and what is supported there.
        FileNotFoundError: ``path`` does not exist.
    """
    file = Path(path).resolve()
    data = file.read_bytes()
    root = Parser(str(file), {k: default_str(v) for k, v in defaults.items()}).parse(data)
    return scene(Context(file), root)
