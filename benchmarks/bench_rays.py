"""Ray-casting benchmark: torchrt's native kernel and tensor traversal beside Embree (embreex), one process.

Meshes: the Stanford bunny (27,864 triangles) and a generated icosphere (subdivisions 8,
1,310,720 triangles). Rays, all from a 512x512 camera framing the mesh:

* ``coherent``: the camera rays (one per pixel);
* ``bounce-out``: from every first hit, a cosine-distributed direction about the *outward*
  normal: the renderer's bounce rays, in the batch size a 512x512 frame gives (most leave a
  convex-ish mesh at once);
* ``bounce-in``: the same about the *inward* normal, so every ray crosses the mesh and hits: the
  worst case for every tracer.

Queries: closest hit and occlusion. Reported: Mrays/s of the native kernel (the default on the
CPU), of the tensor traversal (compiled step, warm; skipped with ``--no-tensor``) and of Embree
(best of 1 and 2 threads, one ``run()`` per thread), the native/Embree ratio, primitive-id
agreement with Embree and exact agreement with the tensor path, BVH build times against Embree's
build + commit, the per-call cost of a 1-ray query, and peak RSS growth per ray in flight.

Run: ``make bench`` or ``python benchmarks/bench_rays.py [--quick] [--no-tensor] [--out benchmarks/RESULTS.md]``.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch
import trimesh
from _machine import cpu_model, load_average

from torchrt import Scene
from torchrt.camera import PerspectiveCamera
from torchrt.geometry.native import NativeAccel
from torchrt.geometry.offset import offset_ray_origin
from torchrt.geometry.traversal import traverse
from torchrt.sampling.hashing import hash_uniform

ROOT = Path(__file__).resolve().parents[1]


def rss_peak_reset() -> None:
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass


def rss_kib(field: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field):
            return int(line.split()[1])
    return 0


def machine() -> str:
    cpu = cpu_model()
    mem = rss_kib_total()
    return (
        f"{cpu}, {os.cpu_count()} cores, {mem / 2**20:.0f} GiB, load {load_average():.2f} at the start; "
        f"Python {platform.python_version()}, torch {torch.__version__} ({torch.get_num_threads()} threads), "
        f"embreex {embree_version()}"
    )


def rss_kib_total() -> int:
    for line in Path("/proc/meminfo").read_text().splitlines():
        if line.startswith("MemTotal"):
            return int(line.split()[1])
    return 0


def embree_version() -> str:
    from importlib.metadata import version

    return version("embreex")


def load_meshes(quick: bool) -> list[tuple[str, np.ndarray, np.ndarray]]:
    bunny = trimesh.load(ROOT / "scenes/meshes/bunny.obj", force="mesh", process=False)
    meshes = [("bunny", np.asarray(bunny.vertices, np.float32), np.asarray(bunny.faces, np.int64))]
    ico = trimesh.creation.icosphere(subdivisions=6 if quick else 8)
    meshes.append((f"icosphere{len(ico.faces) // 1000}k", np.asarray(ico.vertices, np.float32), np.asarray(ico.faces)))
    return meshes


def camera_for(vertices: np.ndarray, res: int) -> PerspectiveCamera:
    lo, hi = vertices.min(0), vertices.max(0)
    center, radius = (lo + hi) / 2, float(np.linalg.norm(hi - lo) / 2)
    fov = 40.0
    dist = radius / math.sin(math.radians(fov / 2)) * 0.8  # the mesh fills the frame
    eye = center + np.array([0.3, 0.2, 1.0]) / np.linalg.norm([0.3, 0.2, 1.0]) * dist
    return PerspectiveCamera.from_look_at(eye.tolist(), center.tolist(), [0, 1, 0], fov=fov, width=res, height=res)


def _cosine_about(n: torch.Tensor, pix: torch.Tensor) -> torch.Tensor:
    u1, u2 = hash_uniform(pix, 0, 0, seed=7), hash_uniform(pix, 0, 1, seed=7)
    r, phi = torch.sqrt(u1), 2 * math.pi * u2
    local = torch.stack([r * torch.cos(phi), r * torch.sin(phi), torch.sqrt((1 - u1).clamp(min=0))], 1)
    helper = torch.where(n[:, :1].abs() > 0.9, torch.tensor([[0.0, 1.0, 0.0]]), torch.tensor([[1.0, 0.0, 0.0]]))
    t = torch.nn.functional.normalize(torch.linalg.cross(helper, n), dim=1)
    b = torch.linalg.cross(n, t)
    return (local[:, :1] * t + local[:, 1:2] * b + local[:, 2:] * n).contiguous()


def make_rays(scene: Scene, cam: PerspectiveCamera) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    pix = torch.arange(cam.num_pixels)
    o, d = cam.generate_rays(pix, torch.full((pix.numel(), 2), 0.5))
    hits = scene.trace(o, d)
    si = scene.interaction(o, d, hits)
    keep = si.valid
    p, n = si.p[keep], si.n[keep]
    n_in = torch.where(((n * d[keep]).sum(1, keepdim=True) > 0), n, -n)  # into the mesh
    return {
        "coherent": (o, d),
        "bounce-out": (offset_ray_origin(p, -n_in), _cosine_about(-n_in, pix[keep])),
        "bounce-in": (offset_ray_origin(p, n_in), _cosine_about(n_in, pix[keep])),
    }


def time_best(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def embree_run(scene, o: np.ndarray, d: np.ndarray, query: str, threads: int):
    if threads == 1:
        return scene.run(o, d, query=query, output=query == "INTERSECT")
    parts = np.array_split(np.arange(o.shape[0]), threads)
    with ThreadPoolExecutor(threads) as ex:
        res = list(ex.map(lambda ix: scene.run(o[ix], d[ix], query=query, output=query == "INTERSECT"), parts))
    if query == "INTERSECT":
        return {k: np.concatenate([r[k] for r in res]) for k in ("primID", "tfar")}
    return np.concatenate(res)


def per_call_us(scene: Scene, repeats: int = 20000) -> tuple[float, float]:
    """Microseconds per 1-ray ``Scene.trace`` and ``Scene.occluded`` call (the fixed cost of a query)."""
    o, d = torch.tensor([[0.0, 0.0, -10.0]]), torch.tensor([[0.0, 0.0, 1.0]])
    out = []
    for fn in (lambda: scene.trace(o, d), lambda: scene.occluded(o, d)):
        for _ in range(200):
            fn()
        t0 = time.perf_counter()
        for _ in range(repeats):
            fn()
        out.append((time.perf_counter() - t0) / repeats * 1e6)
    return out[0], out[1]


def bench_mesh(name, vertices, faces, args) -> tuple[list[dict], dict]:
    import embreex.rtcore_scene as rtcs
    from embreex.mesh_construction import TriangleMesh

    rows = []
    # Builds: a fresh scene each, timed by Scene.build (flattening, tree, wide nodes).
    builds = {}
    for accel in ("native", "tensor"):
        sc = Scene(leaf_size=args.leaf_size, bins=args.bins, accel=accel)
        sc.add_mesh(torch.from_numpy(vertices), torch.from_numpy(faces), name=name)
        sc.build()
        builds[accel] = sc.build_seconds
        if accel == "native":
            scene = sc
    tri = vertices[faces].astype(np.float32)
    t0 = time.perf_counter()
    escene = rtcs.EmbreeScene()
    TriangleMesh(escene, tri)
    escene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32))  # forces the commit
    embree_build = time.perf_counter() - t0
    accel: NativeAccel = scene.native_accel
    data = scene.traversal_data
    call_trace, call_occ = per_call_us(scene)
    info = {
        "mesh": name, "tris": len(faces), "build_native": builds["native"], "build_tensor": builds["tensor"],
        "embree_build": embree_build, "sah": scene.bvh.sah_cost(), "wide_nodes": accel.wide.num_nodes,
        "interleave": accel.interleave, "mib": accel.nbytes / 2**20, "call_trace": call_trace, "call_occ": call_occ,
    }  # fmt: skip
    rays = make_rays(scene, camera_for(vertices, args.res))
    for kind, (o, d) in rays.items():
        n = o.shape[0]
        on, dn = o.numpy(), d.numpy()
        tmin, tmax = torch.zeros(n), torch.full((n,), float("inf"))
        for query in ("closest", "occluded"):
            any_hit = query == "occluded"

            def native_call():
                return accel.occluded(o, d, tmin, tmax) if any_hit else accel.closest(o, d, tmin, tmax)

            rss_peak_reset()
            base = rss_kib("VmRSS")
            native_s = time_best(native_call, args.repeats)
            peak_bytes = max(rss_kib("VmHWM") - base, 0) * 1024
            ours = native_call()
            tensor_rate, exact, first_call = float("nan"), None, float("nan")
            if args.tensor:
                t0 = time.perf_counter()
                ref = traverse(data, o, d, tmin, tmax, any_hit=any_hit, compile=True)
                first_call = time.perf_counter() - t0
                tensor_s = time_best(lambda: traverse(data, o, d, tmin, tmax, any_hit=any_hit, compile=True), 1)
                tensor_rate = n / tensor_s / 1e6
                if any_hit:
                    exact = torch.equal(ours, ref[1] >= 0)
                else:
                    exact = all(torch.equal(a, b) for a, b in zip(ours, ref, strict=True))
            eq = "INTERSECT" if query == "closest" else "OCCLUDED"
            e1 = time_best(lambda: embree_run(escene, on, dn, eq, 1), args.repeats)
            e2 = time_best(lambda: embree_run(escene, on, dn, eq, 2), args.repeats)
            eref = embree_run(escene, on, dn, eq, 1)
            if query == "closest":
                t, prim = ours[0], ours[1]
                eprim = torch.from_numpy(eref["primID"].astype(np.int64))
                et = torch.from_numpy(eref["tfar"])
                agree = float((eprim == prim).double().mean())
                both = (eprim == prim) & (prim >= 0)
                rel = float(((t[both] - et[both]).abs() / et[both].abs().clamp(min=1e-12)).max()) if both.any() else 0.0
                hit_frac = float((prim >= 0).double().mean())
            else:
                agree = float(((torch.from_numpy(eref) != -1) == ours).double().mean())
                rel, hit_frac = float("nan"), float(ours.double().mean())
            native_rate, embree_rate = n / native_s / 1e6, n / min(e1, e2) / 1e6
            rows.append(
                {
                    "mesh": name, "rays": kind, "query": query, "n": n, "native": native_rate, "tensor": tensor_rate,
                    "embree1": n / e1 / 1e6, "embree2": n / e2 / 1e6, "ratio": native_rate / embree_rate,
                    "agree": agree, "rel_t": rel, "hit": hit_frac, "exact": exact, "first_call": first_call,
                    "bytes_per_ray": peak_bytes / n,
                }
            )  # fmt: skip
            r = rows[-1]
            print(
                f"{name:>14} {kind:>10} {query:>8} ({n} rays): native {r['native']:.2f} Mrays/s, tensor "
                f"{r['tensor']:.3f}, embree {r['embree1']:.2f}/{r['embree2']:.2f} (1/2 thr), native/embree "
                f"{r['ratio']:.2f}, agree {agree:.5f}, exact {exact}, tensor first call {first_call:.1f}s",
                flush=True,
            )
    return rows, info


def rel_text(x: float) -> str:
    return "-" if math.isnan(x) else f"{x:.1e}"


def table(rows: list[dict], infos: list[dict]) -> str:
    out = [
        "| mesh | rays | query | rays per call | native Mrays/s | tensor Mrays/s | Embree Mrays/s (1 / 2 thr) "
        "| native / Embree | native = tensor | prim id agree (Embree) | max rel t err | hit frac | RSS bytes/ray |",
        "|---|---|---|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        exact = "-" if r["exact"] is None else ("exact" if r["exact"] else "**differs**")
        tensor = "-" if math.isnan(r["tensor"]) else f"{r['tensor']:.3f}"
        out.append(
            f"| {r['mesh']} | {r['rays']} | {r['query']} | {r['n']:,} | {r['native']:.2f} | {tensor} | "
            f"{r['embree1']:.2f} / {r['embree2']:.2f} | {r['ratio']:.2f} | {exact} | {r['agree'] * 100:.3f}% | "
            f"{rel_text(r['rel_t'])} | {r['hit']:.3f} | {r['bytes_per_ray']:.0f} |"
        )
    out += [
        "",
        "| mesh | triangles | native build s | tensor build s | Embree build + commit s | native / Embree build "
        "| SAH cost | BVH8 nodes | tree + prims MiB | rays in flight per thread | 1-ray trace / occluded us |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for i in infos:
        out.append(
            f"| {i['mesh']} | {i['tris']:,} | {i['build_native']:.3f} | {i['build_tensor']:.2f} | "
            f"{i['embree_build']:.2f} | {i['build_native'] / i['embree_build']:.2f}x | {i['sah']:.1f} | "
            f"{i['wide_nodes']:,} | {i['mib']:.1f} | {i['interleave']} | {i['call_trace']:.0f} / {i['call_occ']:.0f} |"
        )
    return "\n".join(out)


def variants(args) -> str:
    """Native kernel layouts and traversal orders on the same rays: width, child order, rays in flight."""
    configs = [(2, True, 1), (4, True, 1), (8, True, 1), (8, False, 1), (8, True, 4), (8, True, 8)]
    lines = [
        "| mesh | rays | query | " + " | ".join(
            f"BVH{w}{'' if near else ' node order'}{f', {k} in flight' if k > 1 else ''}" for w, near, k in configs
        ) + " |",
        "|---|---|---|" + "---:|" * len(configs),
    ]
    for name, v, f in load_meshes(args.quick):
        scene = Scene(leaf_size=args.leaf_size, bins=args.bins, accel="native")
        scene.add_mesh(torch.from_numpy(v), torch.from_numpy(f), name=name)
        data = scene.traversal_data
        accels = [
            NativeAccel(scene.bvh, data.prims, data.kind, data.prim_id, width=w, interleave=k, near_first=near)
            for w, near, k in configs
        ]
        for kind, (o, d) in make_rays(scene, camera_for(v, args.res)).items():
            b0, b1 = torch.zeros(1), torch.full((1,), float("inf"))
            for query in ("closest", "occluded"):
                rates = [0.0] * len(accels)
                for _ in range(args.repeats):  # alternate the variants, keep each one's best
                    for i, acc in enumerate(accels):
                        fn = acc.occluded if query == "occluded" else acc.closest
                        t0 = time.perf_counter()
                        fn(o, d, b0, b1)
                        rates[i] = max(rates[i], o.shape[0] / (time.perf_counter() - t0) / 1e6)
                line = f"| {name} | {kind} | {query} | " + " | ".join(f"{r:.2f}" for r in rates) + " |"
                print(line, flush=True)
                lines.append(line)
    return "\n".join(lines)


def sweep(args) -> str:
    """Leaf size x bins on the bunny: build time, SAH cost, tensor traversal throughput (closest hit)."""
    name, v, f = load_meshes(True)[0]
    lines = [
        "| leaf size | bins | build s | SAH cost | lane-steps/ray | coherent Mrays/s | bounce-in Mrays/s |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for leaf_size in (1, 2, 4, 8):
        for bins in (8, 16, 32):
            scene = Scene(leaf_size=leaf_size, bins=bins, accel="tensor")
            scene.add_mesh(torch.from_numpy(v), torch.from_numpy(f), name=name)
            scene.build()
            rays = make_rays(scene, camera_for(v, args.res))
            rates, steps = [], 0.0
            for kind in ("coherent", "bounce-in"):
                o, d = rays[kind]
                n = o.shape[0]
                tmin, tmax = torch.zeros(n), torch.full((n,), float("inf"))
                st: dict[str, int] = {}
                traverse(scene.traversal_data, o, d, tmin, tmax, compile=True, stats=st)
                steps = st["steps"] / n
                best = time_best(lambda: traverse(scene.traversal_data, o, d, tmin, tmax, compile=True), args.repeats)
                rates.append(n / best / 1e6)
            line = (
                f"| {leaf_size} | {bins} | {scene.build_seconds:.3f} | {scene.bvh.sah_cost():.1f} | {steps:.1f} | "
                f"{rates[0]:.3f} | {rates[1]:.3f} |"
            )
            print(line, flush=True)
            lines.append(line)
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller mesh and camera (smoke run)")
    ap.add_argument("--res", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--leaf-size", type=int, default=2)
    ap.add_argument("--bins", type=int, default=16)
    ap.add_argument("--mesh", choices=["bunny", "all"], default="all")
    ap.add_argument("--sweep", action="store_true", help="measure leaf size x bins on the bunny instead")
    ap.add_argument("--no-tensor", dest="tensor", action="store_false", help="skip the tensor traversal (slow)")
    ap.add_argument("--variants", action="store_true", help="compare native node widths and visiting orders instead")
    ap.add_argument("--out", type=Path, help="write the table to this markdown file (section replaced)")
    args = ap.parse_args()
    if args.quick:
        args.res, args.repeats = 128, 1
    print(machine())
    if args.sweep:
        text = sweep(args)
        if args.out:
            write_section(args.out, "sweep", "BVH options: leaf size x bins (bunny)", args, text)
        return
    if args.variants:
        text = variants(args)
        if args.out:
            write_section(args.out, "variants", "Native kernel variants: Mrays/s (2 threads)", args, text,
                          command="--variants", options=f"{args.res}x{args.res} camera, best of {args.repeats}")  # fmt: skip
        return
    rows, infos = [], []
    for name, v, f in load_meshes(args.quick):
        if args.mesh == "bunny" and name != "bunny":
            continue
        mesh_rows, info = bench_mesh(name, v, f, args)
        rows += mesh_rows
        infos.append(info)
    text = table(rows, infos)
    print(text)
    if args.out:
        write_section(args.out, "rays", "Ray casting: torchrt vs Embree", args, text)


def write_section(
    path: Path,
    key: str,
    title: str,
    args,
    text: str,
    command: str | None = None,
    options: str | None = None,
    script: str | None = None,
) -> None:
    """Replace (or append) the generated section ``key`` of the results file."""
    if command is None or options is None:
        options = f"{args.res}x{args.res} rays, best of {args.repeats}"
        if key == "sweep":
            command = f"--sweep --res {args.res} --repeats {args.repeats}"
        else:
            command = "--no-tensor" if not args.tensor else ""
            options = f"leaf size {args.leaf_size}, {args.bins} bins, " + options
    section = (
        f"<!-- bench_{key} -->\n## {title}\n\nMachine: {machine()}.\n"
        f"Command: `python benchmarks/{script or ('bench_samplers.py' if key == 'samplers' else 'bench_rays.py')} "
        f"{command}` "
        f"({options}).\n\n{text}\n<!-- /bench_{key} -->\n"
    )
    old = path.read_text() if path.exists() else "# Benchmark results\n"
    if f"<!-- bench_{key} -->" in old:
        head, rest = old.split(f"<!-- bench_{key} -->", 1)
        tail = rest.split(f"<!-- /bench_{key} -->", 1)[1]
        old = head + section + tail.lstrip("\n")
    else:
        old = old.rstrip("\n") + "\n\n" + section
    path.write_text(old)


if __name__ == "__main__":
    main()
