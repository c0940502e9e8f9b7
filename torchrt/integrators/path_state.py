"""The records of the wavefront path tracer: the live paths, a path vertex, and a bounce's sample values.

:class:`PathState` holds one row per live path (a camera lane whose path goes on); every stage of
:mod:`torchrt.integrators.path_stages` reads a state and returns new records, and
:meth:`PathState.take` is the one place where paths are compacted. :class:`Vertex` is what a
surface hit gives the shading stages (the local frame, the outgoing direction, the material), and
:class:`BounceSamples` names the sample dimensions a bounce consumes.

Sample dimensions of bounce ``k`` start at ``CAMERA_DIMENSIONS + k * BOUNCE_DIMENSIONS``
(:mod:`torchrt.sampling.samplers`): ``0`` light selection, ``1`` BSDF lobe, ``2-3`` point on the
light, ``4-5`` BSDF direction, ``6`` Russian roulette (``7`` unused).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch

__all__ = ["BounceSamples", "PathState", "Vertex"]


def _take_fields(record: object, index: torch.Tensor) -> dict[str, object]:
    """Rows ``index`` of every tensor field of a dataclass (``index_select``: several times faster than ``t[i]``)."""
    out: dict[str, object] = {}
    for f in fields(record):  # type: ignore[arg-type]
        value = getattr(record, f.name)
        out[f.name] = value.index_select(0, index) if isinstance(value, torch.Tensor) else value
    return out


@dataclass(frozen=True)
class PathState:
    """The live paths of a wavefront, one row each.

    Attributes:
        lane: (N,) int64 row of the camera batch the path's radiance adds to.
        pixel: (N,) int64 pixel index (a sampler coordinate).
        index: (N,) int64 sample index (a sampler coordinate).
        origin: (N,3) origin of the ray to trace next.
        direction: (N,3) its unit direction.
        beta: (N,3) path throughput (BSDF weights, Russian roulette divided out).
        prev_p: (N,3) the vertex the ray leaves (the camera for camera rays), for the light pdf of MIS.
        prev_n: (N,3) its shading normal (zeros for the camera).
        prev_pdf: (N,) solid-angle density of the BSDF sample that made the ray.
        prev_delta: (N,) bool, that sample was a delta lobe (or the camera): no MIS on what it hits.
        rough_seen: (N,) bool, a non-delta bounce happened on the path (regularization, hidden
            specular emitters).
    """

    lane: torch.Tensor
    pixel: torch.Tensor
    index: torch.Tensor
    origin: torch.Tensor
    direction: torch.Tensor
    beta: torch.Tensor
    prev_p: torch.Tensor
    prev_n: torch.Tensor
    prev_pdf: torch.Tensor
    prev_delta: torch.Tensor
    rough_seen: torch.Tensor

    @staticmethod
    def camera(origin: torch.Tensor, direction: torch.Tensor, pixel: torch.Tensor, index: torch.Tensor) -> PathState:
        """The state of camera rays: unit throughput, lane ``i`` for ray ``i``, no MIS on the first hit."""
        num = origin.shape[0]
        dt, dev = origin.dtype, origin.device
        return PathState(
            lane=torch.arange(num, device=dev), pixel=pixel, index=index, origin=origin, direction=direction,
            beta=torch.ones(num, 3, dtype=dt, device=dev), prev_p=origin, prev_n=torch.zeros_like(origin),
            prev_pdf=torch.zeros(num, dtype=dt, device=dev), prev_delta=torch.ones(num, dtype=torch.bool, device=dev),
            rough_seen=torch.zeros(num, dtype=torch.bool, device=dev),
        )  # fmt: skip

    @property
    def size(self) -> int:
        """Number of live paths."""
        return int(self.lane.shape[0])

    def take(self, index: torch.Tensor) -> PathState:
        """The paths at rows ``index`` (compaction: every stage that ends paths goes through here)."""
        return PathState(**_take_fields(self, index))  # type: ignore[arg-type]

    def replace(self, **changes: torch.Tensor) -> PathState:
        """This state with some fields replaced (same rows)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return PathState(**values)


@dataclass(frozen=True)
class Vertex:
    """A path vertex on a surface, one row per live path (rows of its :class:`PathState`).

    Attributes:
        p: (N,3) the hit point.
        ng: (N,3) unit geometric normal (the side rays are offset to).
        ns: (N,3) unit shading normal, the +z axis of the local frame.
        s: (N,3) first tangent of the local frame (Duff et al. 2017).
        t: (N,3) second tangent.
        wo: (N,3) the direction back along the ray, in the local frame.
        material: (N,) int64 material id (-1: none).
        uv: (N,2) surface coordinates for textured materials, or None.
        delta_only: (N,) bool, the material has only delta lobes (light sampling cannot help).
    """

    p: torch.Tensor
    ng: torch.Tensor
    ns: torch.Tensor
    s: torch.Tensor
    t: torch.Tensor
    wo: torch.Tensor
    material: torch.Tensor
    uv: torch.Tensor | None
    delta_only: torch.Tensor

    def take(self, index: torch.Tensor) -> Vertex:
        """The vertex rows ``index`` (one per light sample when next-event estimation splits)."""
        return Vertex(**_take_fields(self, index))  # type: ignore[arg-type]

    def to_local(self, v: torch.Tensor) -> torch.Tensor:
        """World directions (N,3) in the local frame ``(s, t, ns)``."""
        return torch.stack([(v * self.s).sum(1), (v * self.t).sum(1), (v * self.ns).sum(1)], 1)

    def to_world(self, v: torch.Tensor) -> torch.Tensor:
        """Local directions (N,3) in world space."""
        return v[:, :1] * self.s + v[:, 1:2] * self.t + v[:, 2:] * self.ns


@dataclass(frozen=True)
class BounceSamples:
    """The sample values one bounce consumes (rows of its :class:`PathState`), all in ``[0, 1)``.

    Attributes:
        light_select: (N,) chooses the light (dimension 0).
        bsdf_lobe: (N,) chooses the BSDF lobe (dimension 1).
        light: (N,2) the point on the light (dimensions 2-3).
        bsdf: (N,2) the BSDF direction (dimensions 4-5).
        roulette: (N,) Russian roulette (dimension 6).
    """

    light_select: torch.Tensor
    bsdf_lobe: torch.Tensor
    light: torch.Tensor
    bsdf: torch.Tensor
    roulette: torch.Tensor

    @staticmethod
    def from_pairs(u: torch.Tensor) -> BounceSamples:
        """From the (N,8) dimensions ``Sampler.get_pairs(pixel, index, first, 4)`` returns."""
        return BounceSamples(u[:, 0], u[:, 1], u[:, 2:4], u[:, 4:6], u[:, 6])
