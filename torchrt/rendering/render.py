"""``torchrt.render``: a scene and a camera into a RenderOutput, uniformly or adaptively, resumably.

The loop is short because the parts live elsewhere: the arguments are a
:class:`~torchrt.rendering.settings.RenderSettings`, lanes are shaded by a
:class:`~torchrt.rendering.shading.Shader`, samples go into the film's
:class:`~torchrt.film.accumulator.Accumulator` in passes (:mod:`torchrt.film.passes`), and
checkpoints are :class:`~torchrt.film.checkpoint.Checkpointer`'s.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from torchrt.channels import RenderOutput
from torchrt.film.accumulator import Accumulator, PassInfo
from torchrt.film.adaptive import AdaptiveOptions
from torchrt.film.checkpoint import Checkpointer
from torchrt.film.passes import run_adaptive, run_uniform
from torchrt.rendering.settings import RenderSettings
from torchrt.rendering.shading import Shader
from torchrt.sampling.samplers import resolve_sampler

__all__ = ["FILM_BYTES_PER_PIXEL", "RenderInterrupted", "check_film_fits", "render", "render_settings", "with_motion"]

#: Memory a render holds per pixel, upper estimate: the film's float64 statistics (mean, second
#: moment and even/odd halves of every channel) and the output images; about 1.5 KB was measured
#: for a 512x512 path-traced render.
FILM_BYTES_PER_PIXEL = 2048


class RenderInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`render`: ``partial`` is the image so far, ``checkpoint`` the file written (or None)."""

    def __init__(self, partial: RenderOutput, checkpoint: Path | None) -> None:
        super().__init__("render interrupted")
        self.partial = partial
        self.checkpoint = checkpoint


def render(
    scene: Any,
    spp: int = 1,
    integrator: str = "path",
    sampler: str | None = None,
    seed: int = 0,
    frame: int = 0,
    camera: object | None = None,
    progress: bool = False,
    batch_lanes: int = 1 << 18,
    adaptive: AdaptiveOptions | str | None = None,
    callback: Callable[[PassInfo], None] | None = None,
    clamp: float | None = None,
    clamp_mode: str = "luminance",
    clamp_indirect_only: bool = False,
    outliers: str | None = None,
    checkpoint: str | Path | None = None,
    checkpoint_every: float = 60.0,
    resume: str | Path | None = None,
    **options: object,
) -> RenderOutput:
    """Render ``scene`` through its camera (or ``camera``).

    Args:
        scene: the scene; needs ``scene.camera`` unless ``camera`` is given.
        spp: samples per pixel (>= 1), each with its own sub-pixel jitter; with ``adaptive``
            in budget mode, the average (the total is ``spp x pixels``, exactly).
        integrator: a registered integrator (``path``, ``direct``, ``eyelight``, ``ao``).
        sampler: one of :data:`~torchrt.rendering.settings.SAMPLERS`; ``None``: the scene file's
            (Mitsuba names mapped, :data:`~torchrt.sampling.samplers.MITSUBA_SAMPLERS`), else
            :data:`~torchrt.sampling.samplers.DEFAULT_SAMPLER` (Owen-scrambled Sobol).
        seed: seed of the counter-based random numbers; the same seed gives the same image.
        frame: frame index (decorrelates the random numbers of animation frames).
        camera: a :class:`~torchrt.camera.PerspectiveCamera` overriding the scene's.
        progress: show a progress bar over samples.
        batch_lanes: (sample, pixel) lanes traced together; bounds memory. The image does not
            depend on it (every sample value is a pure function of pixel, index and dimension,
            and each pixel's samples are merged into the film in index order).
        adaptive: ``None`` (uniform ``spp``), ``"quality"``, ``"budget"`` or an
            :class:`~torchrt.film.adaptive.AdaptiveOptions` (lesson L10).
        callback: called after every pass with a :class:`~torchrt.film.accumulator.PassInfo`
            (image, error estimate, active mask, samples per pixel).
        clamp: if given, each sample's colour is clamped to this value (lesson L14), by
            ``clamp_mode`` ``"luminance"`` (colour kept) or ``"channel"``.
        clamp_mode: see ``clamp``.
        clamp_indirect_only: clamp only light that arrived after at least one bounce
            (``path`` and ``direct`` integrators).
        outliers: ``None``; ``"zirr"``: re-weight firefly samples by their brightness
            cascades (Zirr et al. 2018, :class:`~torchrt.film.fireflies.CascadedFilm`); ``"decoro"``:
            drop samples that are alone in their image and luminance neighbourhood (DeCoro et al.
            2010, :class:`~torchrt.film.fireflies.DensityFilm`); lesson L15. The ``variance`` channel
            stays that of the plain samples.
        checkpoint: write the accumulation buffers to this EXR (exact float64, with a preview)
            every ``checkpoint_every`` seconds and when the render is interrupted (Ctrl-C);
            :class:`RenderInterrupted` then carries the partial image.
        checkpoint_every: seconds between checkpoints.
        resume: continue the render saved in this checkpoint (same scene and arguments; ``spp``
            may be larger, except with the ``stratified`` and ``zsobol`` samplers whose points
            depend on it); the result equals the uninterrupted render bit for bit (uniform and
            quality modes).
        **options: integrator options (each integrator's ``options``). ``path`` and ``direct``:
            ``max_depth`` (default: the scene file's, else 8; -1 unbounded; ``direct`` is 2),
            ``rr_depth`` (5), ``strategy`` (``"mis"`` | ``"light"`` | ``"bsdf"``),
            ``hide_emitters`` (False; True hides emitters seen directly, as Mitsuba's; ``"specular"``
            also those seen through mirrors and glass), ``light_sampler`` (``"uniform"`` | ``"power"`` | ``"bvh"``),
            ``sphere_sampling`` (``"cone"`` | ``"area"``), ``split_lights`` (1; up to this many light
            samples per vertex by the light BVH's adaptive splitting, with ``light_sampler="bvh"``),
            ``split_threshold`` (0.9), ``regularize`` (0: off; else the GGX
            roughness given to delta lobes after a non-delta bounce, shrinking as
            ``regularize * spp^(-1/4)``; lesson L16). ``ao``: ``max_distance`` (default
            inf), ``ao_sampling`` (``"cosine"`` (default) or ``"uniform"``).

    Returns:
        RenderOutput with color, albedo, normal, depth, position, mesh_id, spp, ``moments`` (the
        per-pixel means of the samples' luminance and squared luminance), ``motion`` (where the
        integrator gives positions: pixels to the previous frame) and (where a pixel has 2 or
        more samples) ``variance`` (the variance of each pixel's mean colour) and
        ``relative_variance`` (that over ``mean^2 + 0.01``), from float64 Welford statistics.
        albedo, normal and emission are averages over samples; depth, position and mesh id come
        from sample 0.

    Raises:
        ValueError: an unknown integrator, sampler or option (the message lists the allowed
            names), spp < 1, no camera, or a checkpoint made by a different render.
        RenderInterrupted: Ctrl-C during the render (after the checkpoint, if any, is written).
    """
    sampler = resolve_sampler(sampler, scene)
    settings = RenderSettings(
        spp=int(spp), integrator=integrator, sampler=sampler, seed=seed, frame=frame, adaptive=adaptive, clamp=clamp,
        clamp_mode=clamp_mode, clamp_indirect_only=clamp_indirect_only, outliers=outliers, options=options,
        batch_lanes=batch_lanes,
    )  # fmt: skip
    return render_settings(scene, settings, camera=camera, progress=progress, callback=callback,
                           checkpoint=checkpoint, checkpoint_every=checkpoint_every, resume=resume)  # fmt: skip


def _available_bytes(device: Any) -> int | None:
    """Memory free for a new allocation on ``device``: MemAvailable on a Linux CPU, free memory on CUDA; else None."""
    import torch

    dev = torch.device(device)
    if dev.type == "cuda":
        return int(torch.cuda.mem_get_info(dev)[0])
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def check_film_fits(width: int, height: int, device: Any, available: int | None = None) -> None:
    """Refuse a resolution whose film cannot fit in memory, before anything is allocated.

    Args:
        width: the image width in pixels.
        height: the image height in pixels.
        device: where the film would live.
        available: free bytes (default: what the device reports; None where it reports nothing).

    Raises:
        ValueError: ``width x height x FILM_BYTES_PER_PIXEL`` exceeds the free memory.

    Example:
        >>> check_film_fits(64, 64, "cpu", available=1 << 30)
        >>> check_film_fits(100_000, 100_000, "cpu", available=1 << 30)
        Traceback (most recent call last):
        ...
        ValueError: a 100000x100000 render needs about 19073 GiB for its film; cpu has 1.0 GiB free
    """
    free = _available_bytes(device) if available is None else available
    need = width * height * FILM_BYTES_PER_PIXEL
    if free is not None and need > free:
        raise ValueError(
            f"a {width}x{height} render needs about {need / 2**30:.0f} GiB for its film; "
            f"{device} has {free / 2**30:.1f} GiB free"
        )


def render_settings(
    scene: Any,
    settings: RenderSettings,
    camera: object | None = None,
    progress: bool = False,
    callback: Callable[[PassInfo], None] | None = None,
    checkpoint: str | Path | None = None,
    checkpoint_every: float = 60.0,
    resume: str | Path | None = None,
) -> RenderOutput:
    """:func:`render` from a :class:`~torchrt.rendering.settings.RenderSettings` (the other arguments as there)."""
    cam = camera if camera is not None else getattr(scene, "camera", None)
    if cam is not None:
        check_film_fits(int(cam.width), int(cam.height), scene.device)
    shader = Shader(scene, settings, camera)
    height, width = shader.size
    num, spp, adaptive = shader.num_pixels, int(settings.spp), settings.adaptive
    key = settings.key(scene, shader.camera)
    if resume is not None and adaptive is not None and adaptive.mode == "budget":
        raise ValueError("resume is supported for uniform and quality-driven renders, not the budget mode")
    acc = Accumulator(num, scene.device, outliers=settings.outliers, size=(height, width))
    if resume is not None:
        if settings.outliers is not None:
            raise ValueError("resume does not restore the outlier cascades; render without outliers to resume")
        acc.restore(resume, key)
    saver = Checkpointer(checkpoint, checkpoint_every, key, acc, height, width)
    bar = None
    total = spp * num if adaptive is None or adaptive.mode == "budget" else None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="render", unit="sample", unit_scale=True, leave=False)
        bar.update(int(acc.count.sum()))
    try:
        if adaptive is None:
            run_uniform(acc, shader, spp, settings.batch_lanes, bar, callback, (height, width), saver)
        else:
            run_adaptive(acc, shader, adaptive, spp, settings.batch_lanes, bar, callback, (height, width), saver)
    except KeyboardInterrupt:
        saver.save()
        raise RenderInterrupted(acc.output(height, width), saver.path) from None
    finally:
        if bar is not None:
            bar.close()
    saver.save()
    out = with_motion(acc.output(height, width), scene, shader.camera)
    counts = tuple(int(v) for v in out["nonfinite"].sum((0, 2, 3)).tolist())
    return out.with_info(shading=shader.shading, accel=scene.accel, nonfinite=counts)


def with_motion(out: RenderOutput, scene: Any, camera: Any) -> RenderOutput:
    """Add the ``motion`` channel (camera and object motion to the previous frame) where positions exist."""
    if "position" not in out or "mesh_id" not in out or not hasattr(camera, "prev_world_from_camera"):
        return out
    from torchrt.camera.motion import motion_vectors

    prev = getattr(scene, "prev_from_current", None) or None
    motion = motion_vectors(camera, out["position"], out["mesh_id"], prev)
    return RenderOutput({**dict(out.items()), "motion": motion.to(out["position"].device)}, out.info)
