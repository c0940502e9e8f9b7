"""``torchrt.render``: the public entry point that turns a scene and a camera into a RenderOutput."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from torchrt.adaptive import AdaptiveOptions, plan_budget, plan_quality, tonemapped_error
from torchrt.film import Film
from torchrt.integrators.ao import shade_ao
from torchrt.integrators.eyelight import shade_eyelight
from torchrt.integrators.output import RenderOutput, lanes_to_image
from torchrt.integrators.path import PathOptions, shade_path
from torchrt.sampling.samplers import CAMERA_DIMENSIONS, SAMPLER_TYPES, Sampler
from torchrt.scene.scene import Scene

__all__ = [
    "INTEGRATORS", "OUTLIER_METHODS", "SAMPLERS", "PassInfo", "RenderInterrupted", "SampleBlock", "merge_samples",
    "render", "render_samples",
]  # fmt: skip

#: Integrators available now ("direct" is the path tracer with ``max_depth = 2``, as Mitsuba's).
INTEGRATORS = ("path", "direct", "eyelight", "ao")
_PATH_OPTIONS = (
    "max_depth", "rr_depth", "strategy", "hide_emitters", "light_sampler", "sphere_sampling", "regularize",
)  # fmt: skip
#: Options each integrator accepts through ``render(**options)``.
INTEGRATOR_OPTIONS = {
    "path": _PATH_OPTIONS,
    "direct": tuple(o for o in _PATH_OPTIONS if o not in ("max_depth", "rr_depth")),
    "eyelight": (),
    "ao": ("max_distance", "ao_sampling"),
}
#: Per-sample clamping modes (lesson L14): luminance (colour kept) or each channel.
CLAMP_MODES = ("luminance", "channel")
#: Default light selection of the path tracers.
DEFAULT_LIGHT_SAMPLER = "power"
SAMPLERS = SAMPLER_TYPES
#: Channels taken from sample 0 so that they describe one consistent surface per pixel.
_FIRST_SAMPLE = ("depth", "position", "mesh_id")


def render(
    scene: Scene,
    spp: int = 1,
    integrator: str = "path",
    sampler: str = "independent",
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
        integrator: one of :data:`INTEGRATORS`.
        sampler: one of :data:`SAMPLERS`.
        seed: seed of the counter-based random numbers; the same seed gives the same image.
        frame: frame index (decorrelates the random numbers of animation frames).
        camera: a :class:`~torchrt.camera.PerspectiveCamera` overriding the scene's.
        progress: show a progress bar over samples.
        batch_lanes: (sample, pixel) lanes traced together; bounds memory. The image does not
            depend on it (every sample value is a pure function of pixel, index and dimension,
            and each pixel's samples are merged into the film in index order).
        adaptive: ``None`` (uniform ``spp``), ``"quality"``, ``"budget"`` or an
            :class:`~torchrt.adaptive.AdaptiveOptions` (lesson L10).
        callback: called after every pass with a :class:`PassInfo` (image, error estimate,
            active mask, samples per pixel).
        clamp: if given, each sample's colour is clamped to this value (lesson L14), by
            ``clamp_mode`` ``"luminance"`` (colour kept) or ``"channel"``.
        clamp_mode: see ``clamp``.
        clamp_indirect_only: clamp only light that arrived after at least one bounce
            (``path`` and ``direct`` integrators).
        outliers: ``None``; ``"zirr"``: re-weight firefly samples by their brightness
            cascades (Zirr et al. 2018, :class:`~torchrt.fireflies.CascadedFilm`); ``"decoro"``:
            drop samples that are alone in their image and luminance neighbourhood (DeCoro et al.
            2010, :class:`~torchrt.fireflies.DensityFilm`); lesson L15. The ``variance`` channel
            stays that of the plain samples.
        checkpoint: write the accumulation buffers to this EXR (exact float64, with a preview)
            every ``checkpoint_every`` seconds and when the render is interrupted (Ctrl-C);
            :class:`RenderInterrupted` then carries the partial image.
        checkpoint_every: seconds between checkpoints.
        resume: continue the render saved in this checkpoint (same scene and arguments; ``spp``
            may be larger, except with the ``stratified`` and ``zsobol`` samplers whose points
            depend on it); the result equals the uninterrupted render bit for bit (uniform and
            quality modes).
        **options: integrator options (:data:`INTEGRATOR_OPTIONS`). ``path`` and ``direct``:
            ``max_depth`` (default: the scene file's, else 8; -1 unbounded; ``direct`` is 2),
            ``rr_depth`` (5), ``strategy`` (``"mis"`` | ``"light"`` | ``"bsdf"``),
            ``hide_emitters`` (False; True hides emitters seen directly, as Mitsuba's; ``"specular"``
            also those seen through mirrors and glass), ``light_sampler`` (``"uniform"`` | ``"power"`` | ``"bvh"``),
            ``sphere_sampling`` (``"cone"`` | ``"area"``), ``regularize`` (0: off; else the GGX
            roughness given to delta lobes after a non-delta bounce, shrinking as
            ``regularize * spp^(-1/4)``; lesson L16). ``ao``: ``max_distance`` (default
            inf), ``ao_sampling`` (``"cosine"`` (default) or ``"uniform"``).

    Returns:
        RenderOutput with color, albedo, normal, depth, position, mesh_id, spp, ``moments`` (the
        per-pixel means of the samples' luminance and squared luminance), ``motion`` (where the
        integrator gives positions: pixels to the previous frame) and (where a
        pixel has 2 or more samples) ``variance`` (the variance of each pixel's mean colour) and
        ``relative_variance`` (that over ``mean^2 + 0.01``), from float64 Welford statistics.
        albedo, normal and emission are averages over samples; depth, position and mesh id come
        from sample 0.

    Raises:
        ValueError: an unknown integrator, sampler or option (the message lists the allowed
            names), spp < 1, no camera, or a checkpoint made by a different render.
        RenderInterrupted: Ctrl-C during the render (after the checkpoint, if any, is written).
    """
    job = _prepare(
        scene, spp, integrator, sampler, seed, frame, camera, adaptive, clamp, clamp_mode, clamp_indirect_only,
        outliers, options,
    )  # fmt: skip
    adaptive, cam, num, shade, key = job.adaptive, job.cam, job.num, job.shade, job.key
    if resume is not None and adaptive is not None and adaptive.mode == "budget":
        raise ValueError("resume is supported for uniform and quality-driven renders, not the budget mode")
    acc = _Accumulator(num, scene.device, outliers=job.outliers, size=job.size)
    if resume is not None:
        if outliers is not None:
            raise ValueError("resume does not restore the outlier cascades; render without outliers to resume")
        acc.restore(resume, key, cam)
    saver = _Checkpointer(checkpoint, checkpoint_every, key, acc, cam)
    bar = None
    total = int(spp) * num if adaptive is None or adaptive.mode == "budget" else None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="render", unit="sample", unit_scale=True, leave=False)
    if bar is not None:
        bar.update(int(acc.count.sum()))
    try:
        if adaptive is None:
            per_batch = max(1, min(int(spp), batch_lanes // num))
            for s0 in range(int(acc.count.min()), int(spp), per_batch):
                n = torch.full((num,), min(per_batch, int(spp) - s0), dtype=torch.int64, device=scene.device)
                acc.run_pass(shade, n, batch_lanes, bar)
                saver.tick()
                _report(callback, acc, cam, n > 0)
        else:
            _adaptive_passes(acc, shade, adaptive, int(spp), num, batch_lanes, bar, callback, cam, saver)
    except KeyboardInterrupt:
        saver.save()
        raise RenderInterrupted(acc.output(cam), saver.path) from None
    finally:
        if bar is not None:
            bar.close()
    saver.save()
    return _with_motion(acc.output(cam), scene, cam)


def _with_motion(out: RenderOutput, scene: Scene, cam: Any) -> RenderOutput:
    """Add the ``motion`` channel (camera and object motion to the previous frame) where positions exist."""
    if "position" not in out or "mesh_id" not in out or not hasattr(cam, "prev_world_from_camera"):
        return out
    from torchrt.camera.motion import motion_vectors

    prev = getattr(scene, "prev_from_current", None) or None
    motion = motion_vectors(cam, out["position"], out["mesh_id"], prev)
    return RenderOutput({**dict(out.items()), "motion": motion.to(out["position"].device)})


@dataclass(frozen=True)
class _Job:
    """A validated render: ``shade(pixels, sample indices)`` gives each lane's channels."""

    adaptive: AdaptiveOptions | None
    cam: Any
    num: int
    shade: Callable[[torch.Tensor, torch.Tensor], dict[str, torch.Tensor]]
    key: str
    outliers: str | None
    size: tuple[int, int]


def _prepare(
    scene: Scene, spp: int, integrator: str, sampler: str, seed: int, frame: int, camera: object | None,
    adaptive: AdaptiveOptions | str | None, clamp: float | None, clamp_mode: str, clamp_indirect_only: bool,
    outliers: str | None, options: dict[str, object],
) -> _Job:  # fmt: skip
    """Check :func:`render`'s arguments and build the per-lane shading function (raises ValueError)."""
    if integrator not in INTEGRATORS:
        raise ValueError(f"unknown integrator {integrator!r}; available: {', '.join(INTEGRATORS)}")
    unknown = sorted(set(options) - set(INTEGRATOR_OPTIONS[integrator]))
    if unknown:
        allowed = ", ".join(INTEGRATOR_OPTIONS[integrator]) or "none"
        raise ValueError(f"integrator {integrator!r} has no option {unknown[0]!r}; its options: {allowed}")
    if int(spp) < 1:
        raise ValueError(f"spp must be >= 1, got {spp}")
    if sampler not in SAMPLERS:
        raise ValueError(f"unknown sampler {sampler!r}; available: {', '.join(SAMPLERS)}")
    if clamp is not None and not clamp > 0:
        raise ValueError(f"clamp must be > 0, got {clamp}")
    if clamp_mode not in CLAMP_MODES:
        raise ValueError(f"unknown clamp_mode {clamp_mode!r}; available: {', '.join(CLAMP_MODES)}")
    if clamp_indirect_only and integrator not in ("path", "direct"):
        raise ValueError("clamp_indirect_only needs the path or direct integrator")
    if isinstance(adaptive, str):
        adaptive = AdaptiveOptions(mode=adaptive)
    if outliers not in OUTLIER_METHODS:
        raise ValueError(f"unknown outliers method {outliers!r}; available: {', '.join(map(str, OUTLIER_METHODS))}")
    cam = camera if camera is not None else scene.camera
    if cam is None:
        raise ValueError("the scene has no camera; pass camera=PerspectiveCamera(...)")
    stream = seed * 1000003 + frame
    sampler_obj = Sampler(sampler, spp=int(spp), seed=stream, width=cam.width, height=cam.height)
    num = cam.num_pixels
    path_setup = (
        _path_setup(scene, integrator, options, int(spp), track_indirect=clamp is not None and clamp_indirect_only)
        if integrator in ("path", "direct")
        else None
    )
    forward = cam.world_from_camera[:3, 2].to(device=scene.device, dtype=scene.dtype)

    def shade(lane_pix: torch.Tensor, lane_s: torch.Tensor) -> dict[str, torch.Tensor]:
        o, d = cam.generate_rays(
            lane_pix, sampler_obj.get_2d(lane_pix, lane_s, 0), sampler_obj.get_2d(lane_pix, lane_s, 2)
        )
        o, d = o.to(scene.dtype), d.to(scene.dtype)
        if path_setup is not None:
            lights, table, popts = path_setup
            ch = shade_path(scene, lights, table, o, d, forward, lane_pix, lane_s, sampler_obj, popts)
        elif integrator == "ao":
            u = sampler_obj.get_2d(lane_pix, lane_s, CAMERA_DIMENSIONS)
            ch = shade_ao(scene, o, d, forward, u, **options)  # type: ignore[arg-type]
        else:
            ch = shade_eyelight(scene, o, d, forward)
        if clamp is not None:
            from torchrt.fireflies import clamp_samples

            indirect = ch.pop("indirect", None)
            if clamp_indirect_only and indirect is not None:
                ch["color"] = ch["color"] - indirect + clamp_samples(indirect, clamp, clamp_mode)[0]
            else:
                ch["color"] = clamp_samples(ch["color"], clamp, clamp_mode)[0]
        ch.pop("indirect", None)
        c = torch.nan_to_num(ch["color"], nan=0.0, posinf=0.0, neginf=0.0)
        lum = 0.2126 * c[:, 0] + 0.7152 * c[:, 1] + 0.0722 * c[:, 2]
        ch["moments"] = torch.stack([lum, lum * lum], 1)  # averaged per pixel: E[l], E[l^2] (SVGF's moments)
        return ch

    # A checkpoint may be continued to more samples unless the sampler's points depend on spp.
    spp_key = spp if sampler in ("stratified", "zsobol") else "any"
    key = _render_key(scene, cam, spp_key, integrator, sampler, seed, frame, adaptive, clamp, clamp_mode,
                      clamp_indirect_only, outliers, options)  # fmt: skip
    return _Job(adaptive, cam, num, shade, key, outliers, (cam.width, cam.height))


@dataclass(frozen=True)
class SampleBlock:
    """The raw samples of sample indices ``start <= s < stop`` of every pixel (a unit of distributed work).

    Attributes:
        start: first sample index.
        stop: one past the last.
        channels: name -> (stop - start, P, C) float32 lanes, rank-major (rank j is sample
            ``start + j`` of every pixel, pixels in raster order).
    """

    start: int
    stop: int
    channels: dict[str, torch.Tensor]


def _render_args(spp: int, kwargs: dict[str, Any]) -> tuple[Any, ...]:
    """Split :func:`render`-style keyword arguments into those of ``_prepare`` and the integrator options."""
    known = {"integrator": "path", "sampler": "independent", "seed": 0, "frame": 0, "camera": None,
             "clamp": None, "clamp_mode": "luminance", "clamp_indirect_only": False, "outliers": None}  # fmt: skip
    args = {k: kwargs.pop(k, v) for k, v in known.items()}
    for banned in ("adaptive", "resume", "checkpoint", "callback"):
        if kwargs.get(banned) is not None:
            raise ValueError(f"{banned!r} is not available for sample blocks (uniform renders only)")
        kwargs.pop(banned, None)
    kwargs.pop("checkpoint_every", None)
    kwargs.pop("progress", None)
    batch_lanes = int(kwargs.pop("batch_lanes", 1 << 18))
    prep = (spp, args["integrator"], args["sampler"], args["seed"], args["frame"], args["camera"], None,
            args["clamp"], args["clamp_mode"], args["clamp_indirect_only"], args["outliers"], kwargs)  # fmt: skip
    return prep, batch_lanes


def render_samples(scene: Scene, start: int, stop: int, spp: int = 1, **kwargs: Any) -> SampleBlock:
    """Render sample indices ``[start, stop)`` of every pixel, unmerged (see :func:`merge_samples`).

    Every sample is a pure function of (pixel, sample index, dimension, seed), so blocks rendered
    anywhere, in any order and batch size, merge into exactly the image of :func:`render`.

    Args:
        scene: the scene.
        start: first sample index (>= 0).
        stop: one past the last (<= ``spp``).
        spp: the render's total samples per pixel (some samplers' points depend on it).
        **kwargs: :func:`render`'s arguments and integrator options, uniform sampling only.

    Raises:
        ValueError: a bad range, or an argument :func:`render` rejects.
    """
    prep, batch_lanes = _render_args(spp, dict(kwargs))
    if not 0 <= int(start) < int(stop) <= int(spp):
        raise ValueError(f"sample range must satisfy 0 <= start < stop <= spp ({spp}), got [{start}, {stop})")
    job = _prepare(scene, *prep)
    pix_all = torch.arange(job.num, device=scene.device)
    per = max(1, batch_lanes // job.num)
    parts: dict[str, list[torch.Tensor]] = {}
    for j0 in range(int(start), int(stop), per):
        ranks = range(j0, min(int(stop), j0 + per))
        lane_pix = pix_all.repeat(len(ranks))
        lane_s = torch.tensor(list(ranks), device=scene.device).repeat_interleave(job.num)
        for name, v in job.shade(lane_pix, lane_s).items():
            parts.setdefault(name, []).append(v.float().reshape(len(ranks), job.num, -1))
    return SampleBlock(int(start), int(stop), {k: torch.cat(v) for k, v in parts.items()})


def merge_samples(scene: Scene, blocks: list[SampleBlock], spp: int = 1, **kwargs: Any) -> RenderOutput:
    """Merge sample blocks (any order given; merged by sample index) into the RenderOutput of :func:`render`.

    Raises:
        ValueError: blocks that overlap or leave a gap in ``[0, spp)``.
    """
    prep, _ = _render_args(spp, dict(kwargs))
    job = _prepare(scene, *prep)
    blocks = sorted(blocks, key=lambda b: b.start)
    edge = 0
    for b in blocks:
        if b.start != edge:
            raise ValueError(f"sample blocks must tile [0, {spp}) without gaps or overlaps; got [{b.start}, {b.stop})")
        edge = b.stop
    if edge != int(spp):
        raise ValueError(f"sample blocks cover [0, {edge}) of [0, {spp})")
    acc = _Accumulator(job.num, scene.device, outliers=job.outliers, size=job.size)
    pix = torch.arange(job.num, device=scene.device)
    for b in blocks:
        for j in range(b.stop - b.start):
            idx = torch.full((job.num,), b.start + j, dtype=torch.int64, device=scene.device)
            acc._add(pix, idx, {k: v[j].to(scene.device) for k, v in b.channels.items()})
    acc.passes = 1
    return _with_motion(acc.output(job.cam), scene, job.cam)


#: Outlier handling methods of ``render(outliers=...)``.
OUTLIER_METHODS = (None, "zirr", "decoro")


class RenderInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`render`: ``partial`` is the image so far, ``checkpoint`` the file written (or None)."""

    def __init__(self, partial: RenderOutput, checkpoint: Path | None) -> None:
        super().__init__("render interrupted")
        self.partial = partial
        self.checkpoint = checkpoint


def _render_key(*parts: Any) -> str:
    """A description of everything that decides the samples, to refuse resuming a different render."""
    scene, cam = parts[0], parts[1]
    rest = [repr(p) for p in parts[2:]]
    return "|".join([str(getattr(scene, "source", None)), str(scene), f"{cam.width}x{cam.height}",
                     str(cam.world_from_camera.tolist()), *rest])  # fmt: skip


class _Checkpointer:
    """Writes the accumulator to ``path`` at most every ``every`` seconds (and on demand)."""

    def __init__(self, path: str | Path | None, every: float, key: str, acc: _Accumulator, cam: Any) -> None:
        import time

        self.path = Path(path) if path is not None else None
        self.every, self.key, self.acc, self.cam = every, key, acc, cam
        self._clock = time.monotonic
        self._last = self._clock()

    def tick(self) -> None:
        if self.path is not None and self._clock() - self._last >= self.every:
            self.save()

    def save(self) -> None:
        if self.path is None:
            return
        from torchrt.io.checkpoint import save_checkpoint

        state: dict[str, Any] = {"key": self.key, "passes": self.acc.passes, "width": self.cam.width,
                                 "height": self.cam.height}  # fmt: skip
        for name, t in self.acc.sums.items():
            state[f"sum.{name}"] = t
        for name, t in self.acc.first.items():
            state[f"first.{name}"] = t
        save_checkpoint(self.path, self.acc.film, state)
        self._last = self._clock()


@dataclass(frozen=True)
class PassInfo:
    """What a ``render(callback=...)`` sees after each pass (images are (1,C,H,W) float32).

    Attributes:
        index: pass number from 0.
        image: the current mean colour.
        error: the tone-mapped relative variance per pixel (1,1,H,W) (:func:`~torchrt.adaptive.tonemapped_error`).
        active: (1,1,H,W) bool, the pixels that took samples in this pass.
        spp: (1,1,H,W) samples per pixel so far.
    """

    index: int
    image: torch.Tensor
    error: torch.Tensor
    active: torch.Tensor
    spp: torch.Tensor


class _Accumulator:
    """The film (float64 Welford statistics of colour) plus the G-buffer sums of a render."""

    def __init__(
        self, num: int, device: torch.device, outliers: str | None = None, size: tuple[int, int] = (0, 0)
    ) -> None:
        self.film = Film(num, 1, 3, device)
        self.num = num
        self.device = device
        self.sums: dict[str, torch.Tensor] = {}
        self.first: dict[str, torch.Tensor] = {}
        self.passes = 0
        self.cascade = None
        if outliers == "zirr":
            from torchrt.fireflies import CascadedFilm

            self.cascade = CascadedFilm(*size, device=device)  # its 3x3 neighbourhoods are in the image plane
        elif outliers == "decoro":
            from torchrt.fireflies import DensityFilm

            self.cascade = DensityFilm(*size, device=device)  # its neighbourhoods are in the image plane

    def restore(self, path: str | Path, key: str, cam: Any) -> None:
        """Load a checkpoint of the same render (its film was saved as ``num x 1``)."""
        from torchrt.io.checkpoint import load_checkpoint

        film, state = load_checkpoint(path, expect=(self.num, 1, 3), device=self.device)
        if state.get("key") != key:
            raise ValueError(f"{path}: the checkpoint was made by a different render (scene, camera or arguments)")
        self.film, self.passes = film, int(state["passes"])
        self.sums = {k[4:]: v for k, v in state.items() if k.startswith("sum.")}
        self.first = {k[6:]: v for k, v in state.items() if k.startswith("first.")}

    @property
    def count(self) -> torch.Tensor:
        """(P,) int64 samples taken per pixel (also each pixel's next sample index)."""
        return self.film.stats.count.long()

    def run_pass(self, shade: Callable, n: torch.Tensor, batch_lanes: int, bar: Any) -> None:
        """Take ``n[p]`` more samples in pixel ``p`` (indices ``count[p] ...``), rank by rank."""
        count = self.count
        ranks = int(n.max()) if n.numel() else 0
        # Lanes rank-major: rank j holds every pixel with n > j, sample index count + j.
        for j0 in range(0, ranks, max(1, batch_lanes // max(1, int((n > 0).sum())))):
            step = max(1, batch_lanes // max(1, int((n > 0).sum())))
            chunks = []
            for j in range(j0, min(ranks, j0 + step)):
                pix = (n > j).nonzero().flatten()
                chunks.append((pix, count[pix] + j))
            lane_pix = torch.cat([c[0] for c in chunks])
            lane_s = torch.cat([c[1] for c in chunks])
            ch = shade(lane_pix, lane_s)
            start = 0
            for pix, idx in chunks:
                sl = slice(start, start + pix.numel())
                start += pix.numel()
                self._add(pix, idx, {k: v[sl] for k, v in ch.items()})
            if bar is not None:
                bar.update(int(lane_pix.numel()))
        self.passes += 1

    def _add(self, pix: torch.Tensor, idx: torch.Tensor, ch: dict[str, torch.Tensor]) -> None:
        color = torch.nan_to_num(ch["color"].double(), nan=0.0, posinf=0.0, neginf=0.0)
        self.film.add(pix, idx, color)
        if self.cascade is not None:
            self.cascade.add(pix, color)
        for name, lanes in ch.items():
            if name == "color":
                continue
            if name in _FIRST_SAMPLE:
                zero = idx == 0
                if name not in self.first:
                    fill = math.inf if name == "depth" else (-1.0 if name == "mesh_id" else 0.0)
                    self.first[name] = torch.full((self.num, lanes.shape[1]), fill, dtype=lanes.dtype,
                                                  device=self.device)  # fmt: skip
                self.first[name][pix[zero]] = lanes[zero]
            else:
                if name not in self.sums:
                    self.sums[name] = torch.zeros(self.num, lanes.shape[1], dtype=torch.float64, device=self.device)
                self.sums[name].index_add_(0, pix, lanes.double())

    def error(self, pooled_shape: tuple[int, int] | None = None) -> torch.Tensor:
        """(P,) tone-mapped relative variance of each pixel's mean.

        With ``pooled_shape = (H, W)`` the variance is first pooled over feature-similar
        neighbours (:func:`~torchrt.pooled.pooled_variance`, lesson L11), so that a pixel whose
        few samples have not yet found a bright path borrows its neighbours' estimate.
        """
        var = self.film.variance_of_mean()
        needed = ("normal", "albedo")
        if pooled_shape is not None and all(k in self.sums for k in needed) and "depth" in self.first:
            from torchrt.pooled import pooled_variance

            h, w = pooled_shape
            count = self.film.stats.count.clamp(min=1)[:, None]
            img = {k: lanes_to_image((self.sums[k] / count).float(), h, w) for k in needed}
            img["normal"] = torch.nn.functional.normalize(img["normal"], dim=1)
            depth = lanes_to_image(self.first["depth"].float(), h, w)
            mean = lanes_to_image(self.film.mean().float(), h, w)
            pooled = pooled_variance(lanes_to_image(var.float(), h, w), img["normal"], depth, img["albedo"], color=mean)
            var = pooled[0].permute(1, 2, 0).reshape(-1, var.shape[1]).double()
        return tonemapped_error(self.film.mean(), var)

    def output(self, cam: Any) -> RenderOutput:
        count = self.film.stats.count
        out: dict[str, torch.Tensor] = {"color": self.film.mean()}
        if self.cascade is not None:
            out["color"] = self.cascade.estimate()
        for name, total in self.sums.items():
            out[name] = total / count.clamp(min=1)[:, None]
        out.update(self.first)
        if bool((count > 1).any()):
            var = self.film.variance_of_mean()
            out["variance"] = var
            out["relative_variance"] = var / (self.film.mean() ** 2 + 1e-2)
        if "normal" in out:  # the contract's normal is unit length: renormalise the average
            out["normal"] = torch.nn.functional.normalize(out["normal"], dim=1)
        for name, value in out.items():  # nothing non-finite reaches the image (depth is inf on misses)
            if name != "depth":
                out[name] = torch.nan_to_num(value, nan=0.0, posinf=0.0, neginf=0.0)
        out["spp"] = count[:, None]
        return RenderOutput({k: lanes_to_image(v.float(), cam.height, cam.width) for k, v in out.items()})


def _report(callback: Callable[[PassInfo], None] | None, acc: _Accumulator, cam: Any, active: torch.Tensor) -> None:
    if callback is None:
        return
    h, w = cam.height, cam.width
    callback(PassInfo(
        acc.passes - 1, lanes_to_image(acc.film.mean().float(), h, w), lanes_to_image(acc.error().float(), h, w),
        lanes_to_image(active, h, w), lanes_to_image(acc.film.stats.count.float(), h, w),
    ))  # fmt: skip


def _adaptive_passes(
    acc: _Accumulator, shade: Callable, opts: AdaptiveOptions, spp: int, num: int, batch_lanes: int, bar: Any,
    callback: Callable[[PassInfo], None] | None, cam: Any, saver: _Checkpointer,
) -> None:  # fmt: skip
    device = acc.device
    if opts.mode == "quality":
        while True:
            n = plan_quality(acc.count, acc.error((cam.height, cam.width) if opts.pooled else None), opts)
            if int(n.sum()) == 0:
                break
            acc.run_pass(shade, n, batch_lanes, bar)
            saver.tick()
            _report(callback, acc, cam, n > 0)
        return
    budget = spp * num
    first = min(opts.min_spp, spp)
    n = torch.full((num,), first, dtype=torch.int64, device=device)
    acc.run_pass(shade, n, batch_lanes, bar)
    _report(callback, acc, cam, n > 0)
    left = budget - first * num
    for k in range(opts.passes):
        share = left // (opts.passes - k)
        if share <= 0:
            continue
        n = plan_budget(acc.error((cam.height, cam.width) if opts.pooled else None), share)
        acc.run_pass(shade, n, batch_lanes, bar)
        _report(callback, acc, cam, n > 0)
        left -= share


def _path_setup(
    scene: Scene, integrator: str, options: dict[str, object], spp: int, track_indirect: bool = False
) -> tuple[object, object, PathOptions]:
    """The light set, material table and options of a path/direct render (cached on the scene)."""
    from torchrt.lights.lightset import LightSet
    from torchrt.materials.table import MaterialTable

    scene._ready()
    defaults = getattr(scene, "render_options", {}) or {}
    light_sampler = str(options.get("light_sampler", DEFAULT_LIGHT_SAMPLER))
    sphere_sampling = str(options.get("sphere_sampling", "cone"))
    key = (id(scene._data), light_sampler, sphere_sampling)
    cache = scene.__dict__.setdefault("_path_cache", {})
    if key not in cache:
        cache.clear()
        lights = LightSet(scene, light_sampler=light_sampler, sphere_sampling=sphere_sampling)
        cache[key] = (lights, MaterialTable(scene.materials, device=scene.device))
    lights, table = cache[key]
    regularize = float(options.get("regularize", 0.0))  # type: ignore[arg-type]
    if not 0.0 <= regularize <= 1.0:
        raise ValueError(f"regularize must be in [0, 1] (a GGX roughness), got {regularize}")
    if regularize > 0:
        table = table.with_regularized(regularize * spp**-0.25)
    if integrator == "direct":
        max_depth, rr_depth = 2, 1 << 30
    else:
        max_depth = int(options.get("max_depth", defaults.get("max_depth", 8)))  # type: ignore[arg-type]
        rr_depth = int(options.get("rr_depth", 5))  # type: ignore[arg-type]
    hide = options.get("hide_emitters", False)
    if hide not in (False, True, "specular"):
        raise ValueError(f"hide_emitters must be False, True or 'specular', got {hide!r}")
    popts = PathOptions(
        max_depth=max_depth,
        rr_depth=rr_depth,
        strategy=str(options.get("strategy", "mis")),
        hide_emitters=bool(hide),
        hide_specular_emitters=hide == "specular",
        regularize=regularize * spp**-0.25,
        track_indirect=track_indirect,
    )
    return lights, table, popts
