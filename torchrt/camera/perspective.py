"""Pinhole and thin-lens perspective camera, with the matrices reprojection needs.

Camera space is Mitsuba 3's: +z forward, +y up, +x to the image's *left* (``look_at`` puts
``normalize(up x forward)`` in the first column of ``world_from_camera``), so that a scene file
renders the same way round in torchrt and in Mitsuba. Raster space has its origin at the
top-left corner of the image, +x right and +y down, in pixels; pixel ``(i, j)``
covers ``[i, i+1) x [j, j+1)`` and lane ``j * width + i``.

References:
    pbrt-v4 ``PerspectiveCamera`` (``src/pbrt/cameras.h``) and ``LookAt`` (``util/transform.cpp``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import torch

from torchrt.sampling.warps import square_to_uniform_disk_concentric

__all__ = ["PerspectiveCamera", "camera_transforms", "look_at"]


def look_at(origin: torch.Tensor, target: torch.Tensor, up: torch.Tensor) -> torch.Tensor:
    """``world_from_camera`` (4,4) of a camera at ``origin`` looking at ``target``.

    Raises:
        ValueError: ``target == origin`` or ``up`` parallel to the viewing direction.
    """
    forward = target - origin
    if float(forward.norm()) == 0:
        raise ValueError("look_at: target equals origin")
    forward = forward / forward.norm()
    if float(up.norm()) == 0:
        raise ValueError("look_at: up is the zero vector")
    left = torch.linalg.cross(up / up.norm(), forward)
    if float(left.norm()) < 1e-8:
        raise ValueError("look_at: up is parallel to the viewing direction")
    left = left / left.norm()
    new_up = torch.linalg.cross(forward, left)
    m = torch.eye(4, dtype=origin.dtype)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = left, new_up, forward, origin
    return m


def camera_transforms(world: Any, previous: Any | None) -> tuple[torch.Tensor, torch.Tensor]:
    """A camera's ``world_from_camera`` and ``prev_world_from_camera`` as float64 (4,4) tensors.

    The previous one defaults to a copy of the current (a camera that did not move).
    """
    m = torch.as_tensor(world, dtype=torch.float64)
    return m, m.clone() if previous is None else torch.as_tensor(previous, dtype=torch.float64)


@dataclass
class PerspectiveCamera:
    """A perspective camera.

    Args:
        world_from_camera: (4,4) camera-to-world rigid transform.
        fov: field of view in degrees along ``fov_axis``.
        width: image width in pixels.
        height: image height in pixels.
        fov_axis: ``"x"`` (Mitsuba's default) or ``"y"``.
        lens_radius: thin-lens aperture radius (0: pinhole).
        focus_distance: distance of the plane in focus (thin lens only).
        prev_world_from_camera: the previous frame's transform, for motion vectors (defaults to this one).

    Example:
        >>> cam = PerspectiveCamera.from_look_at([0, 0, -5], [0, 0, 0], [0, 1, 0], fov=40, width=8, height=6)
        >>> o, d = cam.generate_rays(torch.tensor([27]), torch.full((1, 2), 0.5))
        >>> d.shape
        torch.Size([1, 3])
    """

    world_from_camera: torch.Tensor
    fov: float
    width: int
    height: int
    fov_axis: str = "x"
    lens_radius: float = 0.0
    focus_distance: float = 1.0
    prev_world_from_camera: torch.Tensor | None = field(default=None)

    def __post_init__(self) -> None:
        if not (0.0 < self.fov < 180.0):
            raise ValueError(f"fov must be in (0, 180) degrees, got {self.fov}")
        if self.width < 1 or self.height < 1:
            raise ValueError(f"resolution must be positive, got {self.width}x{self.height}")
        if self.fov_axis not in ("x", "y"):
            raise ValueError(f"fov_axis must be 'x' or 'y', got {self.fov_axis!r}")
        if self.lens_radius < 0 or self.focus_distance <= 0:
            raise ValueError("lens_radius must be >= 0 and focus_distance > 0")
        self.world_from_camera, self.prev_world_from_camera = camera_transforms(
            self.world_from_camera, self.prev_world_from_camera
        )

    @staticmethod
    def from_look_at(
        origin: list[float] | torch.Tensor,
        target: list[float] | torch.Tensor,
        up: list[float] | torch.Tensor,
        fov: float,
        width: int,
        height: int,
        **kwargs: float | str,
    ) -> PerspectiveCamera:
        """Camera from look-at parameters (see the class for the other arguments)."""
        f64 = torch.float64
        m = look_at(
            torch.as_tensor(origin, dtype=f64), torch.as_tensor(target, dtype=f64), torch.as_tensor(up, dtype=f64)
        )
        return PerspectiveCamera(m, fov, width, height, **kwargs)  # type: ignore[arg-type]

    @property
    def num_pixels(self) -> int:
        """``width * height``."""
        return self.width * self.height

    def _tan_half(self) -> tuple[float, float]:
        """Half extents of the image plane at z = 1 along x and y."""
        t = math.tan(math.radians(self.fov) / 2)
        aspect = self.width / self.height
        return (t, t / aspect) if self.fov_axis == "x" else (t * aspect, t)

    def camera_from_raster(self) -> torch.Tensor:
        """(4,4) map from raster ``(x, y, 1, 1)`` to the camera-space point on the plane z = 1."""
        tx, ty = self._tan_half()
        m = torch.zeros(4, 4, dtype=torch.float64)
        m[0, 0] = -2 * tx / self.width  # raster +x is camera -x (Mitsuba)
        m[0, 3] = tx
        m[1, 1] = -2 * ty / self.height
        m[1, 3] = ty
        m[2, 3] = 1.0
        m[3, 3] = 1.0
        return m

    def raster_from_camera(self) -> torch.Tensor:
        """(4,4) projective map from camera space to ``(x_raster w, y_raster w, z, w)`` with ``w = z``.

        Divide by the last row to get raster coordinates; the third row keeps the view depth.
        """
        tx, ty = self._tan_half()
        m = torch.zeros(4, 4, dtype=torch.float64)
        m[0, 0] = -self.width / (2 * tx)
        m[0, 2] = self.width / 2
        m[1, 1] = -self.height / (2 * ty)
        m[1, 2] = self.height / 2
        m[2, 2] = 1.0
        m[3, 2] = 1.0
        return m

    def project(self, points: torch.Tensor, previous: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Raster coordinates and view depth of world points (this frame's camera, or the previous one).

        Args:
            points: (N,3) world-space points.
            previous: use ``prev_world_from_camera``.

        Returns:
            ``(xy, z)``: (N,2) raster positions and (N,) view-space depth (``<= 0`` is behind the camera).
        """
        m = self.prev_world_from_camera if previous else self.world_from_camera
        assert m is not None
        camera_from_world = torch.linalg.inv(m).to(points)
        pc = points @ camera_from_world[:3, :3].T + camera_from_world[:3, 3]
        h = pc @ self.raster_from_camera()[:, :3].to(points).T
        z = pc[:, 2]
        safe = torch.where(z.abs() > 0, z, torch.ones_like(z))
        return h[:, :2] / safe[:, None], z

    def generate_rays(
        self, pixel_index: torch.Tensor, u_film: torch.Tensor, u_lens: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Primary rays for (pixel, sub-pixel offset) lanes.

        Args:
            pixel_index: (N,) int64 lanes ``y * width + x``.
            u_film: (N,2) offsets in ``[0,1)^2`` inside each pixel.
            u_lens: (N,2) lens samples (thin lens only).

        Returns:
            ``(origin, direction)``: (N,3) float32 world-space origins and unit directions.
        """
        px = (pixel_index % self.width).to(torch.float64) + u_film[:, 0].double()
        py = (pixel_index // self.width).to(torch.float64) + u_film[:, 1].double()
        cfr = self.camera_from_raster().to(pixel_index.device)
        d_cam = torch.stack([px * cfr[0, 0] + cfr[0, 3], py * cfr[1, 1] + cfr[1, 3], torch.ones_like(px)], -1)
        o_cam = torch.zeros_like(d_cam)
        if self.lens_radius > 0:
            if u_lens is None:
                raise ValueError("a thin-lens camera needs u_lens samples")
            lens = self.lens_radius * square_to_uniform_disk_concentric(u_lens.double())
            focus = d_cam * self.focus_distance
            o_cam = torch.cat([lens, torch.zeros_like(lens[:, :1])], -1)
            d_cam = focus - o_cam
        m = self.world_from_camera.to(pixel_index.device)
        o = o_cam @ m[:3, :3].T + m[:3, 3]
        d = torch.nn.functional.normalize(d_cam @ m[:3, :3].T, dim=1)
        return o.float(), d.float()
