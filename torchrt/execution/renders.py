"""Renders split into units: the sample passes of one frame, and the frames of an animation."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from torchrt.channels import RenderOutput
from torchrt.execution.backends import Backend, get_backend
from torchrt.execution.cache import unit_key
from torchrt.execution.units import RenderUnit, render_block, render_frame, split_samples
from torchrt.keys import digest
from torchrt.scene.scene import Scene

__all__ = ["frame_path", "render_frames", "render_passes"]

#: Keyword arguments of :func:`torchrt.render` that a split render decides itself.
_OWN = ("progress", "callback", "checkpoint", "checkpoint_every", "resume")


def _backend(backend: str | Backend) -> tuple[Backend, bool]:
    """The backend, and whether this call made it (and so closes it)."""
    if isinstance(backend, Backend):
        return backend, False
    return get_backend(backend), True


def _source(path: str | os.PathLike[str]) -> str:
    """A scene path as workers see it: absolute (a cluster needs the same path on every node)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such scene file")
    return str(p.resolve())


def _check_kwargs(render_kwargs: dict[str, Any], what: str) -> None:
    bad = [k for k in _OWN if k in render_kwargs]
    if bad:
        raise ValueError(f"{what} does not take {bad[0]!r} (the backend shows progress per unit)")


def render_passes(
    scene: str | os.PathLike[str] | Scene,
    spp: int,
    passes: int,
    backend: str | Backend = "local",
    *,
    overrides: dict[str, Any] | None = None,
    progress: bool = True,
    cache_dir: str | os.PathLike[str] | None = None,
    **render_kwargs: Any,
) -> RenderOutput:
    """Render one frame as ``passes`` sample ranges on ``backend`` and merge them; equals :func:`torchrt.render`.

    ``[0, spp)`` is split by :func:`~torchrt.execution.units.split_samples`; each range is one
    :class:`~torchrt.execution.units.RenderUnit` rendered by
    :func:`~torchrt.rendering.blocks.render_samples`, and the blocks are merged by
    :func:`~torchrt.rendering.blocks.merge_samples`, so the image is bit for bit that of
    ``torchrt.render(scene, spp=spp, **render_kwargs)``. The scene is loaded (from a path) and
    built here, once, and travels to the workers as the backend's shared object (on Ray: once
    into the object store). Every block holds each sample's channels (17 float32 per sample and pixel
    with the path tracer), so the merge holds ``68 x spp x pixels`` bytes.

    Args:
        scene: a scene file or a loaded :class:`~torchrt.scene.Scene`.
        spp: samples per pixel.
        passes: the number of units, ``1 <= passes <= spp``.
        backend: ``"local"`` (default), ``"ray"``, or a :class:`~torchrt.execution.Backend`
            (a backend made here from a name is closed at the end).
        overrides: :func:`torchrt.load_scene` overrides when ``scene`` is a path.
        progress: a progress bar over units.
        cache_dir: keep each finished block there; a rerun renders only the missing ones (the
            cache is keyed by the units, which name the scene by its path, or for a Scene
            object by its ``source`` and summary: use one directory per scene).
        **render_kwargs: :func:`torchrt.render` arguments of a uniform render (``integrator``,
            ``sampler``, ``seed``, ``frame``, ``clamp``, integrator options, ``batch_lanes``).

    Raises:
        ValueError: a bad ``passes`` or an argument :func:`torchrt.render` rejects (checked here,
            before any unit is sent).
        UnitError: a unit kept failing.
    """
    from torchrt.rendering import block_shader, merge_samples

    _check_kwargs(render_kwargs, "render_passes")
    frame = int(render_kwargs.pop("frame", 0))
    if isinstance(scene, Scene):
        if overrides:
            raise ValueError("overrides apply when the scene is given as a path")
        source = f"{getattr(scene, 'source', None)}|{scene}"
    else:
        from torchrt.scene.loader import load_scene

        source = _source(scene)
        scene = load_scene(source, frame=frame, **(overrides or {}))
    ranges = split_samples(spp, passes)
    block_shader(scene, int(spp), **render_kwargs, frame=frame)  # refuse bad arguments here, before any unit is sent
    scene.build()  # the BVH travels with the scene instead of being built by every worker
    units = [RenderUnit(source, frame, a, b, int(spp), dict(render_kwargs), dict(overrides or {})) for a, b in ranges]
    be, owned = _backend(backend)
    try:
        blocks = be.map(render_block, units, shared=scene, progress=progress, desc="passes", cache_dir=cache_dir)
    finally:
        if owned:
            be.close()
    return merge_samples(scene, blocks, spp=int(spp), frame=frame, **render_kwargs)


def frame_path(out_dir: str | os.PathLike[str], frame: int) -> Path:
    """Where :func:`render_frames` writes ``frame``: ``out_dir/frame_{frame:04d}.exr``."""
    return Path(out_dir) / f"frame_{int(frame):04d}.exr"


def _unit_digest(unit: RenderUnit) -> str:
    return digest(unit_key(unit), length=20)


def render_frames(
    scene: str | os.PathLike[str],
    frames: Iterable[int],
    spp: int,
    backend: str | Backend = "local",
    *,
    out_dir: str | os.PathLike[str] | None = None,
    overrides: dict[str, Any] | None = None,
    progress: bool = True,
    **render_kwargs: Any,
) -> list[RenderOutput]:
    """Render animation frames, one unit per frame, on ``backend``.

    Each worker loads ``load_scene(scene, frame=f, **overrides)`` itself (a path is cheap to ship;
    every frame is a different scene) and renders ``torchrt.render(scene, spp, frame=f,
    **render_kwargs)``: the frame index also goes to ``render`` so that frames get decorrelated
    noise. The result of each frame equals that render bit for bit.

    With ``out_dir``, each frame is written to :func:`frame_path` (``frame_0007.exr``, every
    channel, float32, atomically: written under a temporary name, then renamed) as soon as it
    completes, with the unit's description in the header (``torchrt_unit``, a hash of scene path,
    frame, spp, render arguments and overrides). A rerun reads the frames whose file exists and
    renders only the missing ones, so an interrupted or failed animation continues where it
    stopped; an existing file made by a different render (other spp, seed, options) is refused
    rather than silently mixed in or overwritten.

    Args:
        scene: the scene file (it must exist at the same path on every worker's machine).
        frames: frame indices, e.g. ``range(16)``.
        spp: samples per pixel of every frame.
        backend: ``"local"`` (default), ``"ray"``, or a :class:`~torchrt.execution.Backend`.
        out_dir: folder for the EXR files (created); None keeps the frames in memory only.
        overrides: :func:`torchrt.load_scene` overrides (``resolution``, key paths, ...).
        progress: a progress bar over frames.
        **render_kwargs: :func:`torchrt.render` arguments (``integrator``, ``sampler``, ``seed``,
            ``adaptive``, integrator options, ...), without ``frame``.

    Returns:
        The frames' RenderOutputs, in the order of ``frames`` (read back from ``out_dir`` for
        frames rendered before).

    Raises:
        ValueError: repeated frames, a ``frame`` keyword, or an existing file of another render.
        UnitError: a frame kept failing (the frames that finished are written).
    """
    _check_kwargs(render_kwargs, "render_frames")
    if "frame" in render_kwargs:
        raise ValueError("render_frames takes the frames as its 'frames' argument, not 'frame'")
    frames = [int(f) for f in frames]
    if len(set(frames)) != len(frames):
        raise ValueError(f"frames repeat: {frames}")
    source = _source(scene)
    units = [RenderUnit(source, f, 0, int(spp), int(spp), dict(render_kwargs), dict(overrides or {})) for f in frames]
    outputs: dict[int, RenderOutput] = {}
    todo: list[int] = []
    if out_dir is not None:
        from torchrt.io.exr import read_exr, read_exr_metadata

        for k, unit in enumerate(units):
            path = frame_path(out_dir, unit.frame)
            if not path.is_file():
                todo.append(k)
                continue
            stored = read_exr_metadata(path).get("torchrt_unit")
            if stored != _unit_digest(unit):
                raise ValueError(
                    f"{path} exists but was not made by this render (unit {stored!r}, expected "
                    f"{_unit_digest(unit)!r}: other scene, spp or arguments); remove it or use another out_dir"
                )
            outputs[k] = RenderOutput(read_exr(path))
    else:
        todo = list(range(len(units)))

    def write(j: int, out: RenderOutput) -> None:
        if out_dir is None:
            return
        from torchrt.io.exr import write_exr

        unit = pending[j]
        path = frame_path(out_dir, unit.frame)
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.exr")
        meta = {"torchrt_unit": _unit_digest(unit), "scene": unit.scene, "frame": unit.frame, "spp": unit.spp}
        meta.update({k: str(unit.options[k]) for k in ("integrator", "sampler", "seed") if k in unit.options})
        write_exr(tmp, out, metadata=meta)
        os.replace(tmp, path)

    pending = [units[k] for k in todo]
    if pending:
        be, owned = _backend(backend)
        try:
            rendered = be.map(render_frame, pending, progress=progress, desc="frames", on_result=write)
        finally:
            if owned:
                be.close()
        outputs.update(zip(todo, rendered, strict=True))
    return [outputs[k] for k in range(len(units))]
