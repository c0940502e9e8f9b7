"""Screen-space motion vectors: where each pixel's surface point was in the previous frame.

The contract (:mod:`torchrt.channels`): ``motion`` is (1,2,H,W) in pixels, from this frame to the previous
one, so that ``prev_xy = xy + motion``; channel 0 is x (columns), channel 1 is y (rows), and
raster coordinates put pixel ``(row i, column j)``'s centre at ``(j + 0.5, i + 0.5)``.

A surface point ``p`` of shape ``s`` moved with its shape: its previous world position is
``prev_from_current[s] @ p`` (the scene loader keeps this (4,4) per shape for animated scenes).
Projecting both positions, each through its frame's camera, gives the motion of the point:
``motion = project_prev(prev_from_current[s] p) - project(p)``; camera and object motion are
both in it. A background pixel (nothing hit) moves like a point at infinity: only the camera's
rotation counts. A point behind the previous camera gets ``prev_xy = (-1, -1)``, outside the
image, so that reprojection treats it as disoccluded. Motion is computed for the position of
each pixel's sample 0 (the ``position`` channel), so it is exact for that point.

This is the backward (current -> previous) motion that temporal reprojection uses (Schied et al.
2017, Sec. 4.1; Karis 2014, "High quality temporal supersampling").
"""

from __future__ import annotations

import torch

from torchrt.camera.orthographic import OrthographicCamera
from torchrt.camera.perspective import PerspectiveCamera

__all__ = ["motion_vectors"]


def _project_direction(camera: PerspectiveCamera, directions: torch.Tensor, previous: bool) -> torch.Tensor:
    """(N,2) raster position of points at infinity along world ``directions`` (rotation only)."""
    m = camera.prev_world_from_camera if previous else camera.world_from_camera
    assert m is not None
    rot = m[:3, :3].to(directions)
    dc = directions @ rot  # camera-space direction: R^T d, as row vectors
    h = dc @ camera.raster_from_camera()[:, :3].to(directions).T
    z = dc[:, 2]
    safe = torch.where(z.abs() > 0, z, torch.ones_like(z))
    return h[:, :2] / safe[:, None]


def motion_vectors(
    camera: PerspectiveCamera | OrthographicCamera,
    position: torch.Tensor,
    mesh_id: torch.Tensor,
    prev_from_current: list[torch.Tensor] | None = None,
) -> torch.Tensor:
    """(1,2,H,W) float32 motion in pixels from this frame to the previous one (``prev_xy = xy + motion``).

    Args:
        camera: this frame's camera, with ``prev_world_from_camera``.
        position: (1,3,H,W) world position of each pixel's surface (any value where nothing is hit).
        mesh_id: (1,1,H,W) shape index of each pixel, -1 for background.
        prev_from_current: per shape, (4,4) from this frame's to the previous frame's world
            position (identity when missing: static shapes).

    Raises:
        ValueError: shapes that do not match the camera, or a mesh id with no transform.

    Example:
        >>> cam = PerspectiveCamera.from_look_at([0, 0, 5], [0, 0, 0], [0, 1, 0], 40.0, 4, 4)
        >>> pos = torch.zeros(1, 3, 4, 4); ids = torch.zeros(1, 1, 4, 4)
        >>> float(motion_vectors(cam, pos, ids).abs().max()) < 1e-9  # nothing moved (rounding: ~1e-15 px)
        True
    """
    h, w = camera.height, camera.width
    if tuple(position.shape) != (1, 3, h, w) or tuple(mesh_id.shape) != (1, 1, h, w):
        raise ValueError(
            f"position must be (1,3,{h},{w}) and mesh_id (1,1,{h},{w}); "
            f"got {list(position.shape)} and {list(mesh_id.shape)}"
        )
    p = position[0].permute(1, 2, 0).reshape(-1, 3).double()
    ids = mesh_id[0, 0].reshape(-1).round().long()
    hit = ids >= 0
    transforms = list(prev_from_current or [])
    if hit.any() and int(ids.max()) >= len(transforms):
        pad = int(ids.max()) + 1 - len(transforms)
        if transforms:
            raise ValueError(f"mesh id {int(ids.max())} has no prev_from_current transform ({len(transforms)} given)")
        transforms = [torch.eye(4, dtype=torch.float64)] * pad
    p = torch.where(hit[:, None], p, torch.zeros_like(p))
    if transforms:
        m = torch.stack([torch.as_tensor(t, dtype=torch.float64) for t in transforms]).to(p.device)
        mi = m[ids.clamp(min=0)]
        p_prev = (mi[:, :3, :3] @ p[:, :, None])[:, :, 0] + mi[:, :3, 3]
    else:
        p_prev = p
    xy, _ = camera.project(p)
    xy_prev, z_prev = camera.project(p_prev, previous=True)
    behind = hit & (z_prev <= 0)
    xy_prev = torch.where(behind[:, None], torch.full_like(xy_prev, -1.0), xy_prev)
    jj, ii = torch.meshgrid(torch.arange(w, dtype=torch.float64), torch.arange(h, dtype=torch.float64), indexing="xy")
    centre = torch.stack([jj.reshape(-1) + 0.5, ii.reshape(-1) + 0.5, torch.ones(h * w, dtype=torch.float64)], 1)
    dc = centre @ camera.camera_from_raster()[:3, [0, 1, 3]].T  # camera-space point through the pixel centre
    if isinstance(camera, OrthographicCamera):
        # background: the pixel's ray is parallel to the view axis; its sensor point, projected by the previous camera
        m = camera.world_from_camera.to(dc)
        bg_prev = camera.project(dc @ m[:3, :3].T + m[:3, 3], previous=True)[0]
    else:
        # background: the direction through the pixel centre, projected by the previous rotation
        rot = camera.world_from_camera[:3, :3].to(dc)
        bg_prev = _project_direction(camera, dc @ rot.T, previous=True)
    bg_now = centre[:, :2]
    motion = torch.where(hit[:, None], xy_prev - xy, bg_prev - bg_now)
    motion = torch.nan_to_num(motion, nan=0.0, posinf=0.0, neginf=0.0)
    return motion.float().reshape(h, w, 2).permute(2, 0, 1)[None].contiguous()
