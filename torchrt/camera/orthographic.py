"""The orthographic camera (Mitsuba 3's ``orthographic`` sensor): parallel rays from a sensor plane.

In camera space the sensor is the rectangle ``x in [-1, 1]``, ``y in [-1/a, 1/a]`` (``a`` the
image's width over height) on the plane ``z = near_clip``, looking down +z; raster +x is camera
-x, as for the perspective camera (Mitsuba's convention). ``world_from_camera`` may scale: a
``scale`` before the ``lookat`` sizes the sensor in world units, as in Mitsuba.

References:
    Mitsuba 3 ``src/sensors/orthographic.cpp`` and ``orthographic_projection``
    (``include/mitsuba/render/sensor.h``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from torchrt.camera.perspective import camera_transforms, look_at

__all__ = ["OrthographicCamera"]


@dataclass
class OrthographicCamera:
    """An orthographic camera.

    Args:
        world_from_camera: (4,4) camera-to-world transform (rigid, or with a scale that sizes the sensor).
        width: image width in pixels.
        height: image height in pixels.
        near_clip: distance of the sensor plane along the view axis (Mitsuba's default 0.01).
        prev_world_from_camera: the previous frame's transform, for motion vectors (defaults to this one).

    Example:
        >>> cam = OrthographicCamera.from_look_at([0, 0, -5], [0, 0, 0], [0, 1, 0], 8, 4, scale=2.0)
        >>> o, d = cam.generate_rays(torch.tensor([0, 31]), torch.full((2, 2), 0.5))
        >>> d.tolist()
        [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]
    """

    world_from_camera: torch.Tensor
    width: int
    height: int
    near_clip: float = 0.01
    prev_world_from_camera: torch.Tensor | None = field(default=None)

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise ValueError(f"resolution must be positive, got {self.width}x{self.height}")
        if not self.near_clip >= 0:
            raise ValueError(f"near_clip must be >= 0, got {self.near_clip}")
        self.world_from_camera, self.prev_world_from_camera = camera_transforms(
            self.world_from_camera, self.prev_world_from_camera
        )

    @staticmethod
    def from_look_at(
        origin: list[float] | torch.Tensor,
        target: list[float] | torch.Tensor,
        up: list[float] | torch.Tensor,
        width: int,
        height: int,
        scale: float = 1.0,
        **kwargs: float,
    ) -> OrthographicCamera:
        """Camera from look-at parameters; ``scale``: half the sensor's width in world units."""
        f64 = torch.float64
        m = look_at(torch.as_tensor(origin, dtype=f64), torch.as_tensor(target, dtype=f64),
                    torch.as_tensor(up, dtype=f64))  # fmt: skip
        m = m @ torch.diag(torch.tensor([scale, scale, 1.0, 1.0], dtype=f64))
        return OrthographicCamera(m, width, height, **kwargs)  # type: ignore[arg-type]

    @property
    def num_pixels(self) -> int:
        """``width * height``."""
        return self.width * self.height

    def camera_from_raster(self) -> torch.Tensor:
        """(4,4) affine map from raster ``(x, y, 1, 1)`` to the camera-space point on the sensor plane."""
        aspect = self.width / self.height
        m = torch.zeros(4, 4, dtype=torch.float64)
        m[0, 0], m[0, 3] = -2.0 / self.width, 1.0
        m[1, 1], m[1, 3] = -2.0 / (self.height * aspect), 1.0 / aspect
        m[2, 3] = self.near_clip
        m[3, 3] = 1.0
        return m

    def raster_from_camera(self) -> torch.Tensor:
        """(4,4) affine map from camera space to ``(x_raster, y_raster, z, 1)``."""
        aspect = self.width / self.height
        m = torch.zeros(4, 4, dtype=torch.float64)
        m[0, 0], m[0, 3] = -self.width / 2, self.width / 2
        m[1, 1], m[1, 3] = -self.height * aspect / 2, self.height / 2
        m[2, 2] = 1.0
        m[3, 3] = 1.0
        return m

    def project(self, points: torch.Tensor, previous: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Raster coordinates and depth along the view axis (from the camera's origin) of world points."""
        m = self.prev_world_from_camera if previous else self.world_from_camera
        assert m is not None
        camera_from_world = torch.linalg.inv(m).to(points)
        pc = points @ camera_from_world[:3, :3].T + camera_from_world[:3, 3]
        r = self.raster_from_camera().to(points)
        return pc @ r[:2, :3].T + r[:2, 3], pc[:, 2]

    def generate_rays(
        self, pixel_index: torch.Tensor, u_film: torch.Tensor, u_lens: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Primary rays for (pixel, sub-pixel offset) lanes: (N,3) float32 origins and the shared direction."""
        px = (pixel_index % self.width).to(torch.float64) + u_film[:, 0].double()
        py = (pixel_index // self.width).to(torch.float64) + u_film[:, 1].double()
        cfr = self.camera_from_raster().to(pixel_index.device)
        o_cam = torch.stack([px * cfr[0, 0] + cfr[0, 3], py * cfr[1, 1] + cfr[1, 3],
                             torch.full_like(px, self.near_clip)], -1)  # fmt: skip
        m = self.world_from_camera.to(pixel_index.device)
        o = o_cam @ m[:3, :3].T + m[:3, 3]
        d = torch.nn.functional.normalize(m[:3, 2], dim=0).expand_as(o)
        return o.float(), d.float().contiguous()
