"""The scene: triangle meshes and analytic spheres in one BVH, with the ray-casting contract.

``scene.trace(origins, directions, t_max)`` and ``scene.occluded(origins, directions, t_max)``
are the public ray-casting core. A scene is built in code from triangle arrays, trimesh meshes
or files, and spheres; the BVH is (re)built lazily on the first query after a change. Primitive
ids are unified: triangles ``0..T-1`` in insertion order, then spheres ``T..T+S-1``.

Two accelerators answer the queries, with identical results (docs/ray-queries.md):

* ``"native"``: the compiled CPU kernel of :mod:`torchrt.geometry.native`, part of
  :mod:`torchrt.native`'s library (8-wide nodes, all threads, any batch size); float32 scenes on
  the CPU;
* ``"tensor"``: the tensorized traversal of :mod:`torchrt.geometry.traversal`, the portable path
  for any device and dtype, and the reference the native kernel is tested against.

``Scene(accel="auto")`` (the default, or ``TORCHRT_ACCEL``) takes the native kernel where it can
run and loads, and the tensor traversal otherwise.
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from torchrt.checks import ShapeError, check_finite, check_shape
from torchrt.geometry.bvh import DEFAULT_BINS, DEFAULT_LEAF_SIZE, build_bvh
from torchrt.geometry.normals import angle_weighted_normals
from torchrt.geometry.records import Hits, Rays
from torchrt.geometry.spheres import sphere_uv
from torchrt.geometry.traversal import TraversalData, traverse
from torchrt.scene.accel import ACCELS, default_accel
from torchrt.scene.interaction import surface_interaction
from torchrt.scene.records import ScenePrimitives, Shape, SurfaceInteraction

__all__ = ["ACCELS", "Scene", "SceneError", "ScenePrimitives", "Shape", "SurfaceInteraction", "default_accel"]

#: One-element float32 CPU bounds shared by native queries with a scalar t_min / t_max (never written).
_BOUNDS: dict[float, torch.Tensor] = {}


def _same_entries(a: tuple[tuple[Any, ...], ...], b: tuple[tuple[Any, ...], ...]) -> bool:
    """Whether two snapshots of spec lists hold the same objects, position by position (identity, not ``==``)."""
    return all(len(x) == len(y) and all(map(operator.is_, x, y)) for x, y in zip(a, b, strict=True))


class SceneError(ValueError):
    """Invalid scene content; the message names the shape (and file) at fault."""


class Scene:
    """Triangles and spheres in one acceleration structure.

    Args:
        device: where the scene's tensors live and rays are traced (``"cpu"`` or ``"cuda"``).
        dtype: floating dtype of geometry and rays (float32 default; float64 for oracles).
        leaf_size: BVH leaf size (see :func:`torchrt.geometry.bvh.build_bvh`).
        bins: BVH SAH bins.
        accel: ``"auto"``, ``"native"`` or ``"tensor"`` (None: ``TORCHRT_ACCEL``, default ``"auto"``).
            ``"native"`` raises at the first query when it cannot run (a CUDA or float64 scene,
            or a kernel that does not load); ``"auto"`` then falls back to the tensor traversal.

    Example:
        >>> scene = Scene()
        >>> _ = scene.add_sphere([0.0, 0.0, 0.0], 1.0)
        >>> hits = scene.trace(torch.tensor([[0.0, 0.0, -3.0]]), torch.tensor([[0.0, 0.0, 1.0]]))
        >>> float(hits.t[0]), int(hits.prim_id[0])
        (2.0, 0)
    """

    def __init__(
        self,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
        leaf_size: int = DEFAULT_LEAF_SIZE,
        bins: int = DEFAULT_BINS,
        accel: str | None = None,
    ) -> None:
        if dtype not in (torch.float32, torch.float64):
            raise TypeError(f"Scene dtype must be torch.float32 or torch.float64, got {dtype}")
        accel = default_accel() if accel is None else accel
        if accel not in ACCELS:
            raise ValueError(f"accel must be one of {', '.join(ACCELS)}; got {accel!r}")
        self.device = torch.device(device)
        self.dtype = dtype
        self.leaf_size = leaf_size
        self.bins = bins
        self.accel_request = accel
        self._shapes: list[Shape] = []
        self._data: TraversalData | None = None
        self._native: Any = None
        self._version = 0
        self._cache: dict[Any, Any] = {}
        self._cache_version = -1
        self._cache_inputs: tuple[tuple[Any, ...], ...] = ((), (), ())  # the specs the cache was made from
        self.camera: Any = None
        self.build_seconds = 0.0
        # Filled by load_scene; code-built scenes may pass material/emitter to add_mesh/add_sphere.
        self.materials: list[Any] = []
        self.shape_emitters: list[Any] = []
        self._emitters: list[Any] = []
        self.render_options: dict[str, Any] = {}
        self.source: str | None = None
        self.frames, self.frame = 1, 0
        self.prev_from_current: list[torch.Tensor] = []

    # ------------------------------------------------------------------ building
    def add_mesh(
        self,
        vertices: torch.Tensor | Any,
        faces: torch.Tensor | Any,
        normals: torch.Tensor | Any | None = None,
        name: str | None = None,
        material: Any = None,
        emitter: Any = None,
        uv: torch.Tensor | Any | None = None,
        polar_uv: bool = False,
    ) -> int:
        """Add a triangle mesh; returns its shape id.

        Args:
            vertices: (V,3) finite positions (tensor or array-like).
            faces: (F,3) integer vertex indices in ``[0, V)``.
            normals: optional (V,3) per-vertex shading normals.
            uv: optional (V,2) per-vertex surface coordinates (textures); without them a hit's
                uv is its barycentric coordinates, as in Mitsuba 3.
            polar_uv: ``uv`` holds each vertex's local xy, and a hit's uv is the polar
                ``(r, phi / 2 pi)`` of the interpolated xy (Mitsuba 3's disk parameterisation).
            name: label used in error messages and ``info``.
            material: a :class:`~torchrt.scene.specs.MaterialSpec` (None: the default grey).
            emitter: an area :class:`~torchrt.scene.specs.EmitterSpec` or None.

        Raises:
            SceneError: non-finite vertices, out-of-range faces, or wrong shapes.
        """
        label = name or f"mesh {len(self._shapes)}"
        v = self._as_float(vertices, f"{label}: vertices")
        f = torch.as_tensor(faces, device=self.device)
        if f.is_floating_point() or f.dtype == torch.bool:
            raise SceneError(f"{label}: faces must be an integer tensor, got {f.dtype}")
        f = f.to(torch.int64)
        if f.ndim != 2 or f.shape[1] != 3:
            raise SceneError(f"{label}: faces must have shape [F, 3], got {list(f.shape)}")
        if f.numel() and (int(f.min()) < 0 or int(f.max()) >= v.shape[0]):
            raise SceneError(
                f"{label}: face indices must lie in [0, {v.shape[0]}), got [{int(f.min())}, {int(f.max())}]"
            )
        nrm = None
        if normals is not None:
            nrm = self._as_float(normals, f"{label}: normals")
            if nrm.shape != v.shape:
                raise SceneError(f"{label}: normals must match vertices {list(v.shape)}, got {list(nrm.shape)}")
            nrm = torch.nn.functional.normalize(nrm, dim=1)
        tex = None
        if uv is not None:
            tex = self._as_float(uv, f"{label}: uv", width=2)
            if tex.shape[0] != v.shape[0]:
                raise SceneError(f"{label}: uv must have shape [{v.shape[0]}, 2], got {list(tex.shape)}")
        if polar_uv and tex is None:
            raise SceneError(f"{label}: polar_uv needs the vertices' local xy as uv")
        self._shapes.append(Shape("mesh", label, vertices=v, faces=f, normals=nrm, uv=tex, polar_uv=polar_uv))
        return self._added(material, emitter)

    def _added(self, material: Any, emitter: Any) -> int:
        self.materials.append(material)
        self.shape_emitters.append(emitter)
        self._data = None
        self.touch()
        return len(self._shapes) - 1

    # ------------------------------------------------------------------ versions and derived data
    @property
    def version(self) -> int:
        """A counter that grows with every change of shapes, emitters or accelerator (what caches key on)."""
        return self._version

    def touch(self) -> None:
        """Mark the scene as changed, so that what is derived from it is made again.

        Needed after changing a tensor of a material or emitter spec in place; replacing an entry
        of ``materials``, ``shape_emitters`` or ``emitters`` is seen without it (:meth:`cached`), and
        a spec's ``params`` refuse edits (:class:`~torchrt.scene.specs.Params`).
        """
        self._version += 1

    @property
    def emitters(self) -> list[Any]:
        """The scene's emitters that are not shapes (point lights, environment maps)."""
        return self._emitters

    @emitters.setter
    def emitters(self, value: list[Any]) -> None:
        self._emitters = list(value)
        self.touch()

    def cached(self, key: Any, make: Callable[[], Any]) -> Any:
        """A value derived from this scene, made by ``make()`` once per state of the scene and kept with it.

        Integrators keep their light sets and material tables here, so that repeated renders of
        an unchanged scene do not rebuild them, and a changed scene never sees stale ones. The
        state is :attr:`version` (shapes, the accelerator, :meth:`touch`) and the entries of
        ``materials``, ``shape_emitters`` and ``emitters`` by identity: replacing
        ``scene.materials[i]`` (specs are frozen: ``dataclasses.replace`` or a new spec), appending
        an emitter or assigning a new list is seen without :meth:`touch`. A spec's ``params``
        refuse edits; a tensor of one changed in place is not seen: call :meth:`touch` after it.
        """
        inputs = (tuple(self.materials), tuple(self.shape_emitters), tuple(self._emitters))
        if self._cache_version != self._version or not _same_entries(self._cache_inputs, inputs):
            self._cache = {}
            self._cache_version, self._cache_inputs = self._version, inputs
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    def primitives(self) -> ScenePrimitives:
        """The flattened triangles and spheres (building the scene if needed)."""
        self._ready()
        return ScenePrimitives(
            self._tri, self._tri_normals, self._tri_has_normals, self._sph_c, self._sph_r, self._prim_shape,
            self._tri_uv, self._tri_has_uv, self._tri_polar_uv, self._sph_to_local,
        )  # fmt: skip

    def add_mesh_file(
        self, path: str | Path, name: str | None = None, smooth: bool = True, material: Any = None,
        emitter: Any = None,
    ) -> int:  # fmt: skip
        """Add the triangles of a mesh file (:func:`torchrt.io.meshes.read_mesh`: OBJ, PLY, ...); returns its shape id.

        Args:
            path: the file.
            name: label; defaults to the file name.
            smooth: shade with vertex normals: the file's own, or (where it has none) angle-weighted
                ones, as Mitsuba 3 makes them; False: face normals.
            material: as in :meth:`add_mesh`.
            emitter: as in :meth:`add_mesh`.

        Raises:
            SceneError: the file is missing or unreadable, or holds no triangles.
        """
        from torchrt.io.meshes import read_mesh

        path = Path(path)
        try:
            arrays = read_mesh(path)
        except (FileNotFoundError, ValueError) as exc:
            raise SceneError(str(exc)) from None
        vertices = torch.as_tensor(arrays.vertices)
        faces = torch.as_tensor(arrays.faces)
        normals = None
        if smooth:
            normals = torch.as_tensor(arrays.normals) if arrays.normals is not None else None
            normals = angle_weighted_normals(vertices, faces) if normals is None else normals
        return self.add_mesh(vertices, faces, normals, name or path.name, material=material, emitter=emitter)

    def add_trimesh(self, mesh: Any, name: str | None = None, smooth: bool = True) -> int:
        """Add a ``trimesh.Trimesh`` (or load a mesh file through trimesh); returns its shape id.

        Args:
            mesh: a ``trimesh.Trimesh``, a ``trimesh.Scene`` (its geometry is concatenated), or a
                path to any file trimesh reads (OBJ, PLY, STL, GLB/GLTF, OFF).
            name: label; defaults to the file name.
            smooth: use the mesh's vertex normals as shading normals.

        Raises:
            SceneError: the file is missing or unreadable, or holds no triangles.
        """
        import trimesh

        if isinstance(mesh, str | Path):
            path = Path(mesh)
            name = name or path.name
            if not path.is_file():
                raise SceneError(f"{path}: mesh file not found")
            try:
                mesh = trimesh.load(path, force="mesh", process=False)
            except Exception as exc:
                raise SceneError(f"{path}: trimesh could not read it ({exc})") from exc
        if isinstance(mesh, trimesh.Scene):
            mesh = mesh.to_mesh() if hasattr(mesh, "to_mesh") else mesh.dump(concatenate=True)
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise SceneError(f"{name or 'mesh'}: holds no triangles")
        normals = None
        if smooth:
            normals = torch.as_tensor(mesh.vertex_normals.copy())
        return self.add_mesh(torch.as_tensor(mesh.vertices.copy()), torch.as_tensor(mesh.faces.copy()), normals, name)

    def add_sphere(
        self,
        center: torch.Tensor | Any,
        radius: float,
        name: str | None = None,
        material: Any = None,
        emitter: Any = None,
        to_local: torch.Tensor | Any | None = None,
    ) -> int:
        """Add an analytic sphere; returns its shape id (``material``/``emitter`` as in :meth:`add_mesh`).

        ``to_local`` (3,3) rotates world directions into the sphere's own frame, in which its uv
        ``(phi / 2 pi, theta / pi)`` is measured (Mitsuba 3 measures it in the frame of ``to_world``).

        Raises:
            SceneError: non-finite centre, or a radius that is not finite and positive.
        """
        label = name or f"sphere {len(self._shapes)}"
        c = self._as_float(torch.as_tensor(center).reshape(1, 3), f"{label}: center").reshape(3)
        r = float(radius)
        if not (r > 0 and r < float("inf")):
            raise SceneError(f"{label}: radius must be finite and > 0, got {radius}")
        rot = None
        if to_local is not None:
            rot = self._as_float(to_local, f"{label}: to_local")
            if rot.shape != (3, 3):
                raise SceneError(f"{label}: to_local must have shape [3, 3], got {list(rot.shape)}")
        self._shapes.append(Shape("sphere", label, center=c, radius=r, to_local=rot))
        return self._added(material, emitter)

    def _as_float(self, x: Any, what: str, width: int = 3) -> torch.Tensor:
        t = torch.as_tensor(x)
        if not (t.is_floating_point() or t.dtype in (torch.int32, torch.int64)):
            raise SceneError(f"{what} must be a float tensor, got {t.dtype}")
        t = t.to(device=self.device, dtype=self.dtype)
        if t.ndim != 2 or t.shape[1] != width:
            raise SceneError(f"{what} must have shape [N, {width}], got {list(t.shape)}")
        try:
            check_finite(t, what)
        except ValueError as exc:
            raise SceneError(str(exc)) from None
        return t

    def build(self) -> Scene:
        """Flatten the shapes and build the BVH now (otherwise done on the first query)."""
        import time

        start = time.perf_counter()
        tris, tri_shape, tri_normals, has_n, tri_uv, has_uv, polar = [], [], [], [], [], [], []
        for sid, s in enumerate(self._shapes):
            if s.kind == "mesh":
                assert s.vertices is not None and s.faces is not None
                tris.append(s.vertices[s.faces])
                tri_shape.append(torch.full((s.faces.shape[0],), sid, dtype=torch.int64, device=self.device))
                nv = s.normals[s.faces] if s.normals is not None else torch.zeros_like(tris[-1])
                tri_normals.append(nv)
                has_n.append(torch.full((s.faces.shape[0],), s.normals is not None, device=self.device))
                tri_uv.append(s.uv[s.faces] if s.uv is not None else torch.zeros_like(tris[-1][:, :, :2]))
                has_uv.append(torch.full((s.faces.shape[0],), s.uv is not None, device=self.device))
                polar.append(torch.full((s.faces.shape[0],), s.polar_uv, device=self.device))
        spheres = [(sid, s) for sid, s in enumerate(self._shapes) if s.kind == "sphere"]
        kw = {"device": self.device, "dtype": self.dtype}
        self._tri = torch.cat(tris) if tris else torch.zeros((0, 3, 3), **kw)
        self._tri_normals = torch.cat(tri_normals) if tris else torch.zeros((0, 3, 3), **kw)
        self._tri_has_normals = torch.cat(has_n) if tris else torch.zeros(0, dtype=torch.bool, device=self.device)
        self._tri_uv = torch.cat(tri_uv) if tris else torch.zeros((0, 3, 2), **kw)
        self._tri_has_uv = torch.cat(has_uv) if tris else torch.zeros(0, dtype=torch.bool, device=self.device)
        self._tri_polar_uv = torch.cat(polar) if tris else torch.zeros(0, dtype=torch.bool, device=self.device)
        sph_c = torch.stack([s.center for _, s in spheres]) if spheres else torch.zeros((0, 3), **kw)
        sph_r = torch.tensor([s.radius for _, s in spheres], **kw)
        self._sph_c, self._sph_r = sph_c, sph_r
        eye = torch.eye(3, **kw)
        self._sph_to_local = (
            torch.stack([s.to_local if s.to_local is not None else eye for _, s in spheres])
            if any(s.to_local is not None for _, s in spheres)
            else None
        )
        self._prim_shape = torch.cat(
            [*tri_shape, torch.tensor([sid for sid, _ in spheres], dtype=torch.int64, device=self.device)]
        )
        num_tri = self._tri.shape[0]
        prims = torch.cat(
            [self._tri.reshape(num_tri, 9), torch.cat([sph_c, sph_r[:, None], torch.zeros((len(spheres), 5), **kw)], 1)]
        )
        kind = torch.cat([torch.zeros(num_tri, dtype=torch.int64), torch.ones(len(spheres), dtype=torch.int64)])
        kind = kind.to(self.device)
        lo = torch.cat([self._tri.amin(1), sph_c - sph_r[:, None]])
        hi = torch.cat([self._tri.amax(1), sph_c + sph_r[:, None]])
        # Zero-area triangles can never be hit: leave them out of the tree.
        cross = torch.linalg.cross(self._tri[:, 1] - self._tri[:, 0], self._tri[:, 2] - self._tri[:, 0])
        keep = torch.cat([(cross != 0).any(1), torch.ones(len(spheres), dtype=torch.bool, device=self.device)])
        kept = keep.nonzero().flatten()
        use_native = self._resolve_accel() == "native"
        if use_native:
            from torchrt.geometry.native import NativeAccel, build_bvh_native

            bvh = build_bvh_native(lo[kept].contiguous(), hi[kept].contiguous(), self.leaf_size, self.bins)
        else:
            bvh = build_bvh(lo[kept].cpu(), hi[kept].cpu(), leaf_size=self.leaf_size, bins=self.bins).to(self.device)
        self._data = TraversalData(bvh, prims[kept], kind[kept])
        self._data.prim_id = kept[bvh.order]
        self._native = NativeAccel(bvh, self._data.prims, self._data.kind, self._data.prim_id) if use_native else None
        self.bvh = bvh
        self.build_seconds = time.perf_counter() - start
        return self

    def use_accel(self, accel: str) -> Scene:
        """Switch the accelerator (``"auto"``, ``"native"`` or ``"tensor"``); the tree is rebuilt at the next query."""
        if accel not in ACCELS:
            raise ValueError(f"accel must be one of {', '.join(ACCELS)}; got {accel!r}")
        if accel != self.accel_request:
            self.accel_request = accel
            self._data = None
            self._native = None
            self.touch()
        return self

    def _resolve_accel(self) -> str:
        """``"native"`` or ``"tensor"``: what :attr:`accel_request` comes to for this scene here."""
        if self.accel_request == "tensor":
            return "tensor"
        why = None
        if self.device.type != "cpu" or self.dtype != torch.float32:
            why = f"it runs float32 scenes on the CPU, this one is {self.dtype} on {self.device}"
        else:
            from torchrt.geometry import native

            if not native.available():
                why = f"the kernel is unavailable ({native.load_error()})"
        if why is None:
            return "native"
        if self.accel_request == "native":
            raise SceneError(f"accel='native' cannot run: {why}; use accel='auto' or 'tensor'")
        return "tensor"

    @property
    def native_accel(self) -> Any:
        """The :class:`~torchrt.geometry.native.NativeAccel` answering queries, or None on the tensor path."""
        self._ready()
        return self._native

    @property
    def traversal_data(self) -> TraversalData:
        """The tree and leaf-ordered primitives that :func:`~torchrt.geometry.traversal.traverse` reads."""
        return self._ready()

    @property
    def accel(self) -> str:
        """The accelerator that answers this scene's queries: ``"native"`` or ``"tensor"``."""
        self._ready()
        return "native" if self._native is not None else "tensor"

    def accel_description(self) -> str:
        """One line for logs and ``torchrt info``: the accelerator and its tree."""
        self._ready()
        bvh = self.bvh
        if self._native is not None:
            w = self._native.wide
            return (
                f"native kernel, BVH{w.width} ({w.num_nodes} nodes, {w.depth} levels) over a binary SAH tree "
                f"of {bvh.num_nodes} nodes, leaf size {bvh.leaf_size}"
            )
        return (
            f"tensor traversal, binary SAH tree of {bvh.num_nodes} nodes, depth {bvh.depth}, leaf size {bvh.leaf_size}"
        )

    # ------------------------------------------------------------------ queries
    @property
    def num_triangles(self) -> int:
        """Triangles in the scene (degenerate ones included)."""
        return sum(int(s.faces.shape[0]) for s in self._shapes if s.faces is not None)

    @property
    def num_spheres(self) -> int:
        """Analytic spheres in the scene."""
        return sum(1 for s in self._shapes if s.kind == "sphere")

    @property
    def shapes(self) -> tuple[Shape, ...]:
        """The shapes by shape id (meshes and spheres in the order they were added)."""
        return tuple(self._shapes)

    @property
    def shape_names(self) -> list[str]:
        """Shape labels by shape id."""
        return [s.name for s in self._shapes]

    def _ready(self) -> TraversalData:
        if self._data is None:
            self.build()
        assert self._data is not None
        return self._data

    def _check_rays_only(self, origins: torch.Tensor, directions: torch.Tensor) -> None:
        check_shape(origins, ["N", 3], "origins")
        check_shape(directions, ["N", 3], "directions")
        if origins.shape[0] != directions.shape[0]:
            raise ValueError(
                f"origins and directions must have the same N, got {origins.shape[0]} and {directions.shape[0]}"
            )
        for name, x in (("origins", origins), ("directions", directions)):
            if x.dtype != self.dtype:
                raise TypeError(f"{name} must be {self.dtype} like the scene, got {x.dtype}")
            if x.device != self.device:
                raise ValueError(f"{name} are on {x.device}, the scene is on {self.device}")

    def _check_rays(
        self, origins: torch.Tensor, directions: torch.Tensor, t_max: torch.Tensor | float | None
    ) -> torch.Tensor:
        self._check_rays_only(origins, directions)
        n = origins.shape[0]
        if t_max is None:
            return torch.full((n,), float("inf"), dtype=self.dtype, device=self.device)
        t = torch.as_tensor(t_max, dtype=self.dtype, device=self.device)
        if t.ndim == 0:
            t = t.expand(n)
        check_shape(t, [n], "t_max")
        return t.contiguous()

    def _prepare(
        self,
        origins: torch.Tensor,
        directions: torch.Tensor,
        t_min: torch.Tensor | float,
        t_max: torch.Tensor | float | None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Check a query's rays; lanes with a non-finite or zero ray get an empty interval (they miss)."""
        t_max_t = self._check_rays(origins, directions, t_max)
        t_min_t = torch.as_tensor(t_min, dtype=self.dtype, device=self.device)
        if t_min_t.ndim and t_min_t.shape != (origins.shape[0],):  # as the native path's _bound
            raise ShapeError(f"t_min must be a scalar or have shape [{origins.shape[0]}], got {list(t_min_t.shape)}")
        t_min_t = t_min_t.expand(origins.shape[0]).contiguous()
        ok = torch.isfinite(origins).all(1) & torch.isfinite(directions).all(1) & (directions != 0).any(1)
        o = torch.where(ok[:, None], origins, torch.zeros_like(origins))
        d = torch.where(ok[:, None], directions, torch.ones_like(directions))
        return o, d, t_min_t, torch.where(ok, t_max_t, torch.full_like(t_max_t, -1.0))

    def _native_interval(
        self,
        origins: torch.Tensor,
        directions: torch.Tensor,
        t_min: torch.Tensor | float,
        t_max: torch.Tensor | float | None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Checks for the native kernel, which itself makes invalid rays miss: ``(t_min, t_max)`` as (N,) or (1,)."""
        self._check_rays_only(origins, directions)
        n = origins.shape[0]
        return self._bound(t_min, "t_min", n), self._bound(float("inf") if t_max is None else t_max, "t_max", n)

    def _bound(self, value: torch.Tensor | float, name: str, n: int) -> torch.Tensor:
        if isinstance(value, float | int):
            key = float(value)
            cached = _BOUNDS.get(key)
            if cached is None:
                cached = _BOUNDS.setdefault(key, torch.full((1,), key, dtype=torch.float32))
            return cached
        t = torch.as_tensor(value, dtype=self.dtype, device=self.device)
        if t.ndim == 0:
            return t.reshape(1)
        if t.shape != (n,):
            raise ShapeError(f"{name} must be a scalar or have shape [{n}], got {list(t.shape)}")
        return t

    def trace(
        self,
        origins: torch.Tensor,
        directions: torch.Tensor,
        t_max: torch.Tensor | float | None = None,
        *,
        t_min: torch.Tensor | float = 0.0,
        compile: bool | None = None,
    ) -> Hits:
        """Closest hit of each ray ``o + t d``, ``t`` in ``(t_min, t_max)``.

        Args:
            origins: (N,3) ray origins, the scene's dtype and device.
            directions: (N,3) directions (any length; ``t`` is in units of it). Lanes with a
                zero or non-finite direction or origin miss.
            t_max: (N,) or scalar upper bound, default ``inf`` (third, as the ray-casting contract
                has it; ``t_min`` is keyword-only, so no call can swap the two).
            t_min: (N,) or scalar lower bound, default 0 (spawn rays with
                :func:`torchrt.geometry.offset.spawn_rays` rather than raising it).
            compile: force or forbid the compiled step of the tensor traversal (default:
                ``TORCHRT_COMPILE``); the native kernel ignores it.

        Returns:
            :class:`~torchrt.geometry.records.Hits` with ``t``, ``prim_id`` (-1 on a miss) and ``uv``
            (triangle barycentrics, or the sphere's ``(phi/2pi, theta/pi)``).
        """
        data = self._ready()
        # Row-major rays in both paths: torch's reductions (the sphere uv's norm) round by memory layout.
        if isinstance(origins, torch.Tensor) and isinstance(directions, torch.Tensor):  # else the checks say why
            origins, directions = origins.contiguous(), directions.contiguous()
        if self._native is not None:
            o, d = origins, directions
            t, prim, uv = self._native.closest(o, d, *self._native_interval(o, d, t_min, t_max))
        else:
            o, d, t_min_t, t_max_t = self._prepare(origins, directions, t_min, t_max)
            t, prim, uv = traverse(data, o, d, t_min_t, t_max_t, any_hit=False, compile=compile)
        num_tri = self._tri.shape[0]
        is_sph = prim >= num_tri
        if self._sph_c.shape[0] and bool(is_sph.any()):
            sid = (prim - num_tri).clamp(min=0)
            p = o + t.nan_to_num(posinf=0.0)[:, None] * d
            local = p - self._sph_c[sid]
            if self._sph_to_local is not None:
                local = torch.einsum("nij,nj->ni", self._sph_to_local[sid], local)
            uv = torch.where(is_sph[:, None], sphere_uv(local), uv)
        return Hits(t, prim, uv)

    def intersect(self, rays: Rays) -> Hits:
        """Closest hits of a :class:`~torchrt.geometry.records.Rays` record (its ``t_min``/``t_max`` included)."""
        return self.trace(rays.origin, rays.direction, rays.t_max, t_min=rays.t_min)

    def occluded(
        self,
        origins: torch.Tensor,
        directions: torch.Tensor,
        t_max: torch.Tensor | float | None = None,
        *,
        t_min: torch.Tensor | float = 0.0,
        compile: bool | None = None,
    ) -> torch.Tensor:
        """Whether anything is hit with ``t`` in ``(t_min, t_max)`` (any-hit shadow query).

        Returns:
            (N,) bool.
        """
        data = self._ready()
        if self._native is not None:
            return self._native.occluded(origins, directions, *self._native_interval(origins, directions, t_min, t_max))
        o, d, t_min_t, t_max_t = self._prepare(origins, directions, t_min, t_max)
        _, prim, _ = traverse(data, o, d, t_min_t, t_max_t, any_hit=True, compile=compile)
        return prim >= 0

    def interaction(
        self, origins: torch.Tensor, directions: torch.Tensor, hits: Hits, with_uv: bool = False
    ) -> SurfaceInteraction:
        """Positions, normals and shape ids at ``hits`` of the rays ``(origins, directions)`` (and uv if asked)."""
        return surface_interaction(self.primitives(), origins, directions, hits, with_uv)

    def bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        """World-space bounding box ``(lo, hi)`` of the scene, each (3,)."""
        data = self._ready()
        return data.bounds[0, :3], data.bounds[0, 3:]

    def __repr__(self) -> str:
        return (
            f"Scene(shapes={len(self._shapes)}, triangles={self.num_triangles}, spheres={self.num_spheres}, "
            f"device={self.device}, dtype={self.dtype}, accel={self.accel_request!r})"
        )
