"""The native ray kernel against the tensor traversal: the same tree, the same bits.

Every comparison is exact (``torch.equal`` on t, primitive ids and barycentrics): the kernel
repeats the tensor code's roundings and both use the order-free hit rule, so there is no
tolerance to hide behind.
"""

from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys
import textwrap

import pytest
import torch
import trimesh

from torchrt import Scene, SceneError
from torchrt.checks import ShapeError
from torchrt.geometry import native
from torchrt.geometry.bvh import BVH, build_bvh


def test_the_kernel_loads():
    """``make setup`` builds the kernel; if it does not load here, every test below fails for that reason."""
    assert native.available(), f"the native ray kernel did not load: {native.load_error()}"


def _same_tree(a, b) -> bool:
    return (
        torch.equal(a.bounds, b.bounds)
        and torch.equal(a.first, b.first)
        and torch.equal(a.count, b.count)
        and torch.equal(a.order, b.order)
        and a.depth == b.depth
        and a.leaf_size == b.leaf_size
    )


@pytest.mark.parametrize("n", [1, 2, 3, 17, 500, 3000])
@pytest.mark.parametrize("leaf_size", [1, 2, 4, 8])
@pytest.mark.parametrize("bins", [2, 16, 32])
def test_native_build_equals_tensor_build(gen, n, leaf_size, bins):
    lo = torch.rand(n, 3, generator=gen) * 10
    hi = lo + torch.rand(n, 3, generator=gen) * 0.5
    assert _same_tree(build_bvh(lo, hi, leaf_size, bins), native.build_bvh_native(lo, hi, leaf_size, bins))


def test_native_build_equals_tensor_build_degenerate_and_mesh(bunny_mesh):
    lo, hi = torch.zeros(50, 3), torch.ones(50, 3)  # identical centroids: split by position
    assert _same_tree(build_bvh(lo, hi, 4), native.build_bvh_native(lo, hi, 4, 16))
    flat = torch.rand(300, 3, generator=torch.Generator().manual_seed(3))
    flat[:, 2] = 0.5  # all boxes in one plane
    assert _same_tree(build_bvh(flat, flat, 2), native.build_bvh_native(flat, flat, 2, 16))
    tri = torch.tensor(bunny_mesh.vertices, dtype=torch.float32)[torch.tensor(bunny_mesh.faces)]
    assert _same_tree(build_bvh(tri.amin(1), tri.amax(1)), native.build_bvh_native(tri.amin(1), tri.amax(1), 2, 16))
    empty = native.build_bvh_native(torch.zeros(0, 3), torch.zeros(0, 3), 2, 16)
    assert empty.num_nodes == 1 and int(empty.count[0]) == 0


def test_native_build_rejects_bad_options():
    lo = torch.zeros(4, 3)
    with pytest.raises(ValueError, match="leaf_size"):
        native.build_bvh_native(lo, lo, 0, 16)
    with pytest.raises(ValueError, match="bins"):
        native.build_bvh_native(lo, lo, 2, 300)
    with pytest.raises(ValueError, match="float32 CPU"):
        native.build_bvh_native(lo.double(), lo.double(), 2, 16)
    with pytest.raises(ValueError, match="width"):
        native.collapse(build_bvh(lo, lo + 1), width=6)


def _soup(gen, n_tri=400, n_sph=12, leaf_size=4, accel="native"):
    v0 = torch.rand(n_tri, 3, generator=gen) * 4 - 2
    tri = torch.cat([v0[:, None], v0[:, None] + (torch.rand(n_tri, 2, 3, generator=gen) - 0.5) * 1.5], 1)
    scene = Scene(leaf_size=leaf_size, accel=accel)
    scene.add_mesh(tri.reshape(-1, 3), torch.arange(3 * n_tri).reshape(-1, 3))
    for _ in range(n_sph):
        scene.add_sphere(torch.rand(3, generator=gen) * 4 - 2, float(torch.rand(1, generator=gen)) * 0.3 + 0.05)
    return scene


def _twin(scene: Scene) -> Scene:
    """The same shapes under the tensor traversal."""
    other = Scene(leaf_size=scene.leaf_size, bins=scene.bins, accel="tensor")
    for shape in scene.shapes:  # the same shapes, in the same order
        if shape.kind == "mesh":
            other.add_mesh(shape.vertices, shape.faces, shape.normals, shape.name)
        else:
            other.add_sphere(shape.center, shape.radius, shape.name)
    other.materials, other.shape_emitters = list(scene.materials), list(scene.shape_emitters)
    return other


def _assert_same(scene: Scene, o, d, t_max=None, t_min=0.0) -> float:
    """Native and tensor agree exactly on closest hits and occlusion; returns the hit fraction."""
    assert scene.accel == "native"
    ref = _twin(scene)
    a, b = scene.trace(o, d, t_max, t_min=t_min), ref.trace(o, d, t_max, t_min=t_min)
    assert torch.equal(a.prim_id, b.prim_id)
    assert torch.equal(a.t, b.t)
    assert torch.equal(a.uv, b.uv)
    assert torch.equal(scene.occluded(o, d, t_max, t_min=t_min), ref.occluded(o, d, t_max, t_min=t_min))
    return float((a.prim_id >= 0).double().mean())


@pytest.mark.parametrize("leaf_size", [1, 2, 4, 8])
@pytest.mark.parametrize("width", [2, 4, 8])
def test_soup_with_spheres_agrees_exactly(gen, leaf_size, width, monkeypatch):
    monkeypatch.setattr(native, "DEFAULT_WIDTH", width)
    scene = _soup(gen, leaf_size=leaf_size)
    o = torch.randn(6000, 3, generator=gen) * 3
    d = torch.rand(6000, 3, generator=gen) * 4 - 2 - o
    assert scene.native_accel.width == width
    assert _assert_same(scene, o, d) > 0.5


def test_watertight_at_vertices_and_edges_from_inside(gen):
    ico = trimesh.creation.icosphere(subdivisions=3)
    v = torch.tensor(ico.vertices, dtype=torch.float32)
    scene = Scene(accel="native")
    scene.add_mesh(v, torch.tensor(ico.faces))
    edges = torch.tensor(ico.edges_unique)
    targets = torch.cat([v.repeat(4, 1), 0.5 * (v[edges[:, 0]] + v[edges[:, 1]])])
    o = (torch.rand(targets.shape[0], 3, generator=gen) - 0.5) * 0.2
    assert _assert_same(scene, o, targets - o) == 1.0  # every ray leaves the closed mesh through it


def test_bunny_and_its_vertices(gen, bunny_mesh):
    scene = Scene(accel="native")
    scene.add_trimesh(bunny_mesh)
    lo, hi = scene.bounds()
    target = lo + (hi - lo) * torch.rand(20000, 3, generator=gen)
    o = target + torch.nn.functional.normalize(torch.randn(20000, 3, generator=gen), dim=1) * 0.4
    assert _assert_same(scene, o, target - o) > 0.3
    bv = torch.tensor(bunny_mesh.vertices, dtype=torch.float32)
    c = bv.mean(0).expand_as(bv).contiguous()
    assert _assert_same(scene, c, bv - c) == 1.0


def test_occlusion_and_closest_with_per_ray_bounds(gen):
    scene = _soup(gen)
    o = torch.randn(4000, 3, generator=gen) * 3
    d = torch.rand(4000, 3, generator=gen) * 4 - 2 - o
    t = scene.trace(o, d).t
    factor = torch.where(torch.arange(4000) % 2 == 0, 0.999, 1.001)
    t_max = torch.where(torch.isfinite(t), t * factor, torch.rand(4000, generator=gen) * 10)
    t_min = torch.rand(4000, generator=gen) * 0.3
    _assert_same(scene, o, d, t_max, t_min)
    occ = scene.occluded(o, d, t_max)
    assert torch.equal(occ, torch.isfinite(t) & (t < t_max))
    _assert_same(scene, o, d, 0.7, 0.1)  # scalar bounds are shared by every ray


def test_invalid_rays_and_empty_scene_miss(gen):
    scene = _soup(gen)
    o = torch.randn(8, 3, generator=gen)
    d = torch.randn(8, 3, generator=gen)
    d[0] = 0.0
    d[1, 0] = float("nan")
    o[2, 2] = float("inf")
    d[3] = float("-inf")
    hits = scene.trace(o, d)
    assert (hits.prim_id[:4] == -1).all() and torch.isinf(hits.t[:4]).all() and (hits.uv[:4] == 0).all()
    assert not scene.occluded(o, d)[:4].any()
    _assert_same(scene, o, d)
    empty = Scene(accel="native")
    assert empty.accel == "native"
    out = empty.trace(o, d)
    assert (out.prim_id == -1).all() and not torch.isnan(out.t).any()
    assert not empty.occluded(o, d).any()


@pytest.mark.parametrize("n", [0, 1, 7, 255, 257, 1001])
def test_batch_sizes(gen, n):
    scene = _soup(gen)
    o = torch.randn(n, 3, generator=gen) * 3
    d = torch.rand(n, 3, generator=gen) * 4 - 2 - o
    hits = scene.trace(o, d)
    assert hits.t.shape == (n,) and hits.prim_id.shape == (n,) and hits.uv.shape == (n, 2)
    assert scene.occluded(o, d).shape == (n,)
    if n:
        _assert_same(scene, o, d)


def test_four_million_rays_equal_their_chunks(gen, bunny_mesh):
    """A 4M-ray batch gives the bits of the same rays traced in small batches and in another order."""
    scene = Scene(accel="native")
    scene.add_trimesh(bunny_mesh)
    lo, hi = scene.bounds()
    n = 1 << 22
    o = lo + (hi - lo) * torch.rand(n, 3, generator=gen) * 1.2 - 0.1 * (hi - lo)
    d = torch.randn(n, 3, generator=gen)
    big = scene.trace(o, d)
    for sl in (slice(0, 4099), slice(n - 5000, n), slice(1 << 21, (1 << 21) + 333)):
        part = scene.trace(o[sl], d[sl])
        assert torch.equal(part.t, big.t[sl]) and torch.equal(part.prim_id, big.prim_id[sl])
    perm = torch.randperm(n, generator=gen)[:50000]
    shuffled = scene.trace(o[perm], d[perm])
    assert torch.equal(shuffled.t, big.t[perm]) and torch.equal(shuffled.uv, big.uv[perm])
    _assert_same(scene, o[perm[:3000]], d[perm[:3000]])


def test_thread_counts_give_identical_bits(gen, bunny_mesh):
    scene = Scene(accel="native")
    scene.add_trimesh(bunny_mesh)
    o = torch.randn(50000, 3, generator=gen) * 0.2
    d = torch.randn(50000, 3, generator=gen)
    threads = torch.get_num_threads()
    try:
        results = []
        for k in (1, 2, 3):
            torch.set_num_threads(k)
            results.append((scene.trace(o, d), scene.occluded(o, d, 0.05)))
    finally:
        torch.set_num_threads(threads)
    for hits, occ in results[1:]:
        assert torch.equal(hits.t, results[0][0].t) and torch.equal(hits.prim_id, results[0][0].prim_id)
        assert torch.equal(hits.uv, results[0][0].uv) and torch.equal(occ, results[0][1])


def _child_trace(conn) -> None:
    """Runs in a forked process, where the parent's worker threads are gone.

    torch's own OpenMP pool does not survive a fork (a parallel torch op hangs there), so the scene
    is built on one torch thread; the query then asks for two threads, and 2000 rays are enough for
    the kernel to use its (fresh) worker pool while torch's ops stay below their parallel grain.
    """
    torch.set_num_threads(1)
    scene = Scene(accel="native")
    scene.add_sphere([0.0, 0.0, 0.0], 1.0)
    accel = scene.native_accel
    o = torch.zeros(2000, 3)
    o[:, 2] = -3.0
    d = torch.zeros(2000, 3)
    d[:, 2] = 1.0
    bounds = torch.zeros(1), torch.full((1,), float("inf"))
    torch.set_num_threads(2)
    t, _, _ = accel.closest(o, d, *bounds)
    conn.send(float(t.sum()))


def test_kernel_works_after_fork(gen):
    scene = _soup(gen)
    scene.trace(torch.randn(20000, 3, generator=gen), torch.randn(20000, 3, generator=gen))  # starts the workers
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_child_trace, args=(child,))
    proc.start()
    assert parent.poll(60), "the forked child hung"
    assert parent.recv() == pytest.approx(4000.0)
    proc.join(10)
    assert proc.exitcode == 0


def test_custom_ops_in_a_compiled_graph(gen):
    scene = _soup(gen, n_tri=50, n_sph=2)
    acc = scene.native_accel
    o = torch.randn(300, 3, generator=gen) * 3
    d = torch.rand(300, 3, generator=gen) * 4 - 2 - o
    t_min, t_max = torch.zeros(300), torch.full((300,), float("inf"))

    def f(o, d):
        t, prim, _ = acc.closest(o, d, t_min, t_max)
        return torch.where(prim >= 0, t, 0.0) * 2.0, acc.occluded(o, d, t_min, t_max)

    eager = f(o, d)
    compiled = torch.compile(f, fullgraph=True, backend="eager")(o, d)
    assert torch.equal(eager[0], compiled[0]) and torch.equal(eager[1], compiled[1])
    direct = torch.ops.torchrt.closest_hit(*acc._args(), o, d, t_min, t_max, *acc._tree())
    assert torch.equal(direct[0], acc.closest(o, d, t_min, t_max)[0])


def _edited(bvh, **fields):
    """``bvh`` with some of its arrays replaced (a tree edited by hand)."""
    kw = {f: getattr(bvh, f) for f in ("bounds", "first", "count", "order", "depth", "leaf_size")}
    return BVH(**{**kw, **fields})


def test_collapse_refuses_trees_the_kernel_would_read_outside_of(gen):
    """Each of these crashed (a cycle: stack overflow; a leaf past the slots: a read out of bounds) or was
    silently wrong (a root leaf of 17) before collapse checked the tree."""
    lo = torch.rand(40, 3, generator=gen)
    bvh = build_bvh(lo, lo + 0.1, 2)
    inner, leaves = (bvh.count == 0).nonzero().flatten(), (bvh.count > 0).nonzero().flatten()
    cycle = bvh.first.clone()
    cycle[inner[1]] = inner[1]
    beyond = bvh.first.clone()
    beyond[leaves[-1]] = 10**6
    big = bvh.count.clone()
    big[leaves[0]] = 17
    root_leaf = _edited(bvh, bounds=bvh.bounds[:2], first=torch.zeros(1, dtype=torch.int64),
                        count=torch.tensor([17]), order=bvh.order[:17])  # fmt: skip
    for bad, match in ((_edited(bvh, first=cycle), "inconsistent tree"), (_edited(bvh, first=beyond), "inconsistent"),
                       (_edited(bvh, count=big), "inconsistent"), (root_leaf, "inconsistent"),
                       (_edited(bvh, first=bvh.first.int()), "int64"), (_edited(bvh, bounds=bvh.bounds[:5]), "bounds"),
                       (_edited(bvh, depth=10**6), "deeper")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            native.collapse(bad)
    with pytest.raises(ValueError, match="prims must be a CPU tensor of shape"):
        native.NativeAccel(bvh, torch.zeros(39, 9), torch.zeros(40, dtype=torch.int64), torch.arange(40))


def test_the_custom_operators_check_every_scene_tensor(gen):
    """``torch.ops.torchrt.*`` take tensors from any caller: the wrong dtype, width or layout is a ValueError."""
    acc = _soup(gen, n_tri=50, n_sph=2).native_accel
    nodes, prims, kind, ids, box = acc._args()
    tree = acc._tree()
    o, d, lo, hi = torch.zeros(4, 3), torch.ones(4, 3), torch.zeros(1), torch.ones(1)
    for args, match in (((nodes, prims.double(), kind, ids, box), "prims"),
                        ((nodes, prims, kind.int(), ids, box), "kind"), ((nodes, prims, kind, ids[:-1], box), "ids"),
                        ((nodes[:, :128], prims, kind, ids, box), "nodes"),
                        ((nodes, prims.t().contiguous().t(), kind, ids, box), "prims"),
                        ((nodes, prims, kind, ids, box[:3]), "root_box")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            torch.ops.torchrt.closest_hit(*args, o, d, lo, hi, *tree)
    with pytest.raises(ValueError, match="root node"):
        torch.ops.torchrt.any_hit(nodes, prims, kind, ids, box, o, d, lo, hi, tree[0], 10**6, *tree[2:])
    with pytest.raises(ValueError, match=r"\(N,3\)"):
        acc.closest(torch.zeros(3), torch.ones(3), lo, hi)


def test_both_builders_refuse_non_finite_boxes():
    lo = torch.zeros(4, 3)
    hi = torch.ones(4, 3)
    hi[2, 1] = float("nan")
    for build in (build_bvh, lambda a, b: native.build_bvh_native(a, b, 2, 16)):
        with pytest.raises(ValueError, match="finite"):
            build(lo, hi)
        with pytest.raises(ValueError, match="finite"):
            build(lo - float("inf"), lo)


def test_a_t_min_of_another_length_is_refused_on_both_paths(gen):
    scene = _soup(gen, n_tri=20, n_sph=1)
    o, d = torch.zeros(5, 3), torch.ones(5, 3)
    for s in (scene, _twin(scene)):
        for t_min in (torch.zeros(1), torch.zeros(4)):
            with pytest.raises(ShapeError, match="t_min"):
                s.trace(o, d, t_min=t_min)


def test_accel_choice_and_errors(gen, monkeypatch):
    assert Scene().accel_request == "auto"
    scene = _soup(gen, accel="auto")
    assert scene.accel == "native" and "BVH8" in scene.accel_description()
    assert Scene(dtype=torch.float64, accel="auto").accel == "tensor"
    with pytest.raises(SceneError, match="float32 scenes on the CPU"):
        Scene(dtype=torch.float64, accel="native").build()
    with pytest.raises(ValueError, match="accel must be one of auto, native, tensor"):
        Scene(accel="embree")
    monkeypatch.setenv("TORCHRT_ACCEL", "tensor")
    assert Scene().accel_request == "tensor"
    monkeypatch.setenv("TORCHRT_ACCEL", "gpu")
    with pytest.raises(ValueError, match="TORCHRT_ACCEL must be one of"):
        Scene()
    with pytest.raises(TypeError, match="float32 CPU"):
        scene.native_accel.closest(torch.zeros(2, 3).double(), torch.ones(2, 3).double(), torch.zeros(1), torch.ones(1))
    with pytest.raises(ValueError, match=r"\(N,3\)"):
        scene.native_accel.closest(torch.zeros(2, 3), torch.ones(3, 3), torch.zeros(1), torch.ones(1))


def test_unloadable_kernel_warns_once_and_falls_back(tmp_path):
    """With no packaged library and run-time builds forbidden: one warning, and the tensor traversal."""
    code = textwrap.dedent(
        """
        import warnings, torch
        from torchrt import native
        native._packaged = lambda: []
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            from torchrt import Scene, SceneError
            a = Scene(); a.add_sphere([0, 0, 0], 1.0)
            b = Scene(); b.add_sphere([0, 0, 0], 1.0)
            hits = a.trace(torch.tensor([[0.0, 0, -3]]), torch.tensor([[0.0, 0, 1]]))
            print(a.accel, b.accel, float(hits.t[0]))
        print(sum("native kernels are unavailable" in str(w.message) for w in caught))
        try:
            c = Scene(accel="native"); c.add_sphere([0, 0, 0], 1.0); c.build()
        except SceneError as exc:
            print("refused:", "TORCHRT_NATIVE_BUILD=0" in str(exc))
        """
    )
    env = {**os.environ, "TORCHRT_NATIVE_BUILD": "0", "TORCHRT_NATIVE_CACHE": str(tmp_path), "TORCHRT_ACCEL": "auto"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    assert out.split() == ["tensor", "tensor", "2.0", "1", "refused:", "True"]


def test_runtime_build_into_the_cache_and_stale_libraries(tmp_path, monkeypatch):
    """The fallback build makes a library that loads; one built from other source is refused."""
    from torchrt import native as lib_native
    from torchrt.native import build

    monkeypatch.setenv("TORCHRT_NATIVE_CACHE", str(tmp_path))
    spec = lib_native.spec()
    path, reasons = build.find_library(spec, [], allow_build=True)
    assert path is not None and path.parent == tmp_path, reasons
    assert build.recorded_hash(path) == build.source_hash(spec)
    lib = lib_native._open(path)
    assert not isinstance(lib, str) and lib.trt_version() == lib_native.ABI_VERSION
    # found again in the cache, without a build
    again, _ = build.find_library(spec, [], allow_build=False)
    assert again == path
    # a library whose build record names another source is refused
    stale = tmp_path / "stale.so"
    stale.write_bytes(path.read_bytes())
    build.write_build_info(stale, "0" * 16, ["-march=native"])
    found, why = build.find_library(spec, [stale], allow_build=False)
    assert found == path and any("another source" in w for w in why)
    missing = lib_native._open(tmp_path / "missing.so")
    assert isinstance(missing, str)


@pytest.mark.parametrize("width", [2, 4, 8])
def test_rays_in_flight_and_visit_order_do_not_change_results(gen, width):
    """Interleaving rays, node width and child order change the time only, not a bit of the result."""
    scene = _soup(gen, n_tri=300, n_sph=6)
    data = scene.traversal_data
    o = torch.randn(3000, 3, generator=gen) * 3
    d = torch.rand(3000, 3, generator=gen) * 4 - 2 - o
    d[::97] = 0.0  # invalid rays mixed in
    t_min, t_max = torch.rand(3000, generator=gen) * 0.2, torch.rand(3000, generator=gen) * 6
    results = []
    for interleave in (1, 4, 8):
        for near_first in (True, False):
            acc = native.NativeAccel(
                scene.bvh, data.prims, data.kind, data.prim_id, width=width, interleave=interleave,
                near_first=near_first,
            )  # fmt: skip
            results.append((*acc.closest(o, d, t_min, t_max), acc.occluded(o, d, t_min, t_max)))
    for other in results[1:]:
        assert all(torch.equal(a, b) for a, b in zip(results[0], other, strict=True))
    with pytest.raises(ValueError, match="interleave"):
        native.NativeAccel(scene.bvh, data.prims, data.kind, data.prim_id, interleave=3)


def test_native_build_of_large_nodes_is_the_same_on_any_thread_count(gen):
    """Nodes near the root are binned and partitioned by several threads; the tree stays the tensor build's."""
    lo = torch.rand(150000, 3, generator=gen) * torch.tensor([10.0, 3.0, 1.0])
    hi = lo + torch.rand(150000, 3, generator=gen) * 0.05
    ref = build_bvh(lo, hi, 2, 16)
    threads = torch.get_num_threads()
    try:
        for k in (1, 2, 4):
            torch.set_num_threads(k)
            assert _same_tree(ref, native.build_bvh_native(lo, hi, 2, 16)), k
    finally:
        torch.set_num_threads(threads)
