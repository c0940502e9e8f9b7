"""Ray-casting benchmark: torchrt's BVH traversal beside Embree (embreex), same rays, one process.

Meshes: the Stanford bunny (27,864 triangles) and a generated icosphere (subdivisions 8,
1,310,720 triangles). Rays: coherent primary rays of a 512x512 camera framing the mesh, and
incoherent rays: cosine-distributed directions about the inward normal at each first hit, so
that every ray crosses the mesh and hits (a miss is cheap for both tracers and would flatter
neither). Queries: closest hit and occlusion.

Reported: Mrays/s for torchrt (compiled step, warm) and Embree (best of 1 and 2 threads; one
``run()`` call traces on one thread), their ratio, primitive-id agreement and the relative t
error of agreeing hits, BVH build time against Embree's scene build + commit, and peak RSS
growth while tracing.

Run: ``make bench`` or ``python benchmarks/bench_rays.py [--quick] [--sweep] [--out benchmarks/RESULTS.md]``.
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
from _machine import cpu_model

from torchrt import Scene
from torchrt.camera import PerspectiveCamera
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
        f"{cpu}, {os.cpu_count()} cores, {mem / 2**20:.0f} GiB; Python {platform.python_version()}, "
        f"torch {torch.__version__} ({torch.get_num_threads()} threads), embreex {embree_version()}"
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


def make_rays(scene: Scene, cam: PerspectiveCamera) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    pix = torch.arange(cam.num_pixels)
    o, d = cam.generate_rays(pix, torch.full((pix.numel(), 2), 0.5))
    hits = scene.trace(o, d)
    si = scene.interaction(o, d, hits)
    keep = si.valid
    p, n = si.p[keep], si.n[keep]
    n = torch.where(((n * d[keep]).sum(1, keepdim=True) > 0), n, -n)  # n now points into the mesh
    u1, u2 = hash_uniform(pix[keep], 0, 0, seed=7), hash_uniform(pix[keep], 0, 1, seed=7)
    r, phi = torch.sqrt(u1), 2 * math.pi * u2
    local = torch.stack([r * torch.cos(phi), r * torch.sin(phi), torch.sqrt((1 - u1).clamp(min=0))], 1)
    helper = torch.where(n[:, :1].abs() > 0.9, torch.tensor([[0.0, 1.0, 0.0]]), torch.tensor([[1.0, 0.0, 0.0]]))
    t = torch.nn.functional.normalize(torch.linalg.cross(helper, n), dim=1)
    b = torch.linalg.cross(n, t)
    wi = local[:, :1] * t + local[:, 1:2] * b + local[:, 2:] * n
    return {"coherent": (o, d), "incoherent": (offset_ray_origin(p, n), wi.contiguous())}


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


def bench_mesh(name, vertices, faces, args) -> list[dict]:
    import embreex.rtcore_scene as rtcs
    from embreex.mesh_construction import TriangleMesh

    rows = []
    # Builds.
    scene = Scene(leaf_size=args.leaf_size, bins=args.bins)
    scene.add_mesh(torch.from_numpy(vertices), torch.from_numpy(faces), name=name)
    scene.build()
    build_t = scene.build_seconds
    tri = vertices[faces].astype(np.float32)
    t0 = time.perf_counter()
    escene = rtcs.EmbreeScene()
    TriangleMesh(escene, tri)
    escene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32))  # forces the commit
    embree_build = time.perf_counter() - t0
    cam = camera_for(vertices, args.res)
    rays = make_rays(scene, cam)
    data = scene._data
    for kind, (o, d) in rays.items():
        n = o.shape[0]
        on, dn = o.numpy(), d.numpy()
        tmin, tmax = torch.zeros(n), torch.full((n,), float("inf"))
        for query in ("closest", "occluded"):
            any_hit = query == "occluded"
            t0 = time.perf_counter()
            stats: dict[str, int] = {}
            t, prim, _ = traverse(data, o, d, tmin, tmax, any_hit=any_hit, compile=True, stats=stats)
            first_call = time.perf_counter() - t0
            rss_peak_reset()
            base = rss_kib("VmRSS")
            ours = time_best(lambda: traverse(data, o, d, tmin, tmax, any_hit=any_hit, compile=True), args.repeats)
            peak_mib = (rss_kib("VmHWM") - base) / 1024
            eq = "INTERSECT" if query == "closest" else "OCCLUDED"
            e1 = time_best(lambda: embree_run(escene, on, dn, eq, 1), args.repeats)
            e2 = time_best(lambda: embree_run(escene, on, dn, eq, 2), args.repeats)
            ref = embree_run(escene, on, dn, eq, 1)
            if query == "closest":
                eprim = torch.from_numpy(ref["primID"].astype(np.int64))
                et = torch.from_numpy(ref["tfar"])
                agree = float((eprim == prim).double().mean())
                both = (eprim == prim) & (prim >= 0)
                rel = float(((t[both] - et[both]).abs() / et[both].abs().clamp(min=1e-12)).max()) if both.any() else 0.0
                hit_frac = float((prim >= 0).double().mean())
            else:
                agree = float(((torch.from_numpy(ref) != -1) == (prim >= 0)).double().mean())
                rel, hit_frac = float("nan"), float((prim >= 0).double().mean())
            ours_mrays, embree_mrays = n / ours / 1e6, n / min(e1, e2) / 1e6
            rows.append(
                {
                    "mesh": name, "tris": len(faces), "rays": kind, "query": query, "n": n,
                    "ours": ours_mrays, "embree1": n / e1 / 1e6, "embree2": n / e2 / 1e6,
                    "ratio": ours_mrays / embree_mrays, "agree": agree, "rel_t": rel, "hit": hit_frac,
                    "steps": stats["steps"] / n, "first_call": first_call, "peak_mib": peak_mib,
                    "build": build_t, "embree_build": embree_build, "sah": scene.bvh.sah_cost(),
                }
            )  # fmt: skip
            r = rows[-1]
            print(
                f"{name:>14} {kind:>10} {query:>8}: torchrt {r['ours']:.3f} Mrays/s, embree {r['embree1']:.2f}/"
                f"{r['embree2']:.2f} (1/2 thr), ratio {r['ratio']:.3f}, agree {agree:.5f}, rel_t {rel:.2e}, "
                f"hit {hit_frac:.3f}, steps/ray {r['steps']:.1f}, peak {peak_mib:.0f} MiB, first call {first_call:.1f}s",
                flush=True,
            )
    return rows


def rel_text(x: float) -> str:
    return "-" if math.isnan(x) else f"{x:.1e}"


def table(rows: list[dict]) -> str:
    out = [
        "| mesh | triangles | rays | query | torchrt Mrays/s | Embree Mrays/s (1 / 2 thr) | torchrt / Embree | prim id agree"
        " | max rel t err | hit frac | lane-steps/ray | RSS growth MiB |",
        "|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        out.append(
            f"| {r['mesh']} | {r['tris']:,} | {r['rays']} | {r['query']} | {r['ours']:.3f} | {r['embree1']:.2f} / "
            f"{r['embree2']:.2f} | {r['ratio']:.3f} | {r['agree'] * 100:.3f}% | "
            f"{rel_text(r['rel_t'])} | {r['hit']:.3f} | {r['steps']:.1f} | "
            f"{r['peak_mib']:.0f} |"
        )
    out += [
        "",
        "| mesh | torchrt BVH build s | Embree build + commit s | build ratio | SAH cost |",
        "|---|---:|---:|---:|---:|",
    ]
    seen = set()
    for r in rows:
        if r["mesh"] in seen:
            continue
        seen.add(r["mesh"])
        out.append(
            f"| {r['mesh']} | {r['build']:.2f} | {r['embree_build']:.2f} | {r['build'] / r['embree_build']:.1f}x | "
            f"{r['sah']:.1f} |"
        )
    return "\n".join(out)


def sweep(args) -> str:
    """Leaf size x bins on the bunny: build time, SAH cost, traversal throughput (incoherent, closest)."""
    name, v, f = load_meshes(True)[0]
    lines = [
        "| leaf size | bins | build s | SAH cost | lane-steps/ray | coherent Mrays/s | incoherent Mrays/s |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for leaf_size in (1, 2, 4, 8):
        for bins in (8, 16, 32):
            scene = Scene(leaf_size=leaf_size, bins=bins)
            scene.add_mesh(torch.from_numpy(v), torch.from_numpy(f), name=name)
            scene.build()
            rays = make_rays(scene, camera_for(v, args.res))
            rates, steps = [], 0.0
            for kind in ("coherent", "incoherent"):
                o, d = rays[kind]
                n = o.shape[0]
                tmin, tmax = torch.zeros(n), torch.full((n,), float("inf"))
                st: dict[str, int] = {}
                traverse(scene._data, o, d, tmin, tmax, compile=True, stats=st)
                steps = st["steps"] / n
                best = time_best(lambda: traverse(scene._data, o, d, tmin, tmax, compile=True), args.repeats)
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
    rows = []
    for name, v, f in load_meshes(args.quick):
        if args.mesh == "bunny" and name != "bunny":
            continue
        rows += bench_mesh(name, v, f, args)
    text = table(rows)
    print(text)
    if args.out:
        write_section(args.out, "rays", "Ray casting: torchrt vs Embree", args, text)


def write_section(
    path: Path, key: str, title: str, args, text: str, command: str | None = None, options: str | None = None
) -> None:
    """Replace (or append) the generated section ``key`` of the results file."""
    if command is None or options is None:
        options = f"{args.res}x{args.res} rays, best of {args.repeats}"
        if key == "sweep":
            command = f"--sweep --res {args.res} --repeats {args.repeats}"
        else:
            command, options = "", f"leaf size {args.leaf_size}, {args.bins} bins, " + options
    section = (
        f"<!-- bench_{key} -->\n## {title}\n\nMachine: {machine()}.\n"
        f"Command: `python benchmarks/{'bench_samplers.py' if key == 'samplers' else 'bench_rays.py'} {command}` "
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
