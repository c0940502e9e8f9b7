"""Path-tracing benchmark: torchrt beside Mitsuba 3 (``llvm_ad_rgb``), one process, same scenes.

1. Throughput: path samples per second on the Cornell box (scenes/cornell_box.xml) at 256x256,
   max depth 5 and 8. torchrt runs warm with its default options (ray queries in the native
   kernel), and a second timed render measures the share of its time inside ``Scene.trace`` and
   ``Scene.occluded``; Mitsuba renders the same geometry (through :func:`to_mitsuba`; its own
   ``path`` integrator, independent sampler), timed on the second render so that its kernel JIT
   is excluded.
2. Equal-time error: relMSE (epsilon 0.01) against a converged Mitsuba image, after the same
   wall time (two budgets: torchrt's 64 and 256 spp), on the Cornell box, the two-sphere-light
   room and the many-lights scene (1,000 lights). Mitsuba's spp is searched until its render
   time is within 15% of torchrt's; the last column scales the error ratio by the two times
   (relMSE x seconds, the inverse of Monte Carlo efficiency), which removes what is left of the
   mismatch. torchrt uses Sobol and the light BVH; Mitsuba its best sampler among independent and
   ``multijitter`` (it has no Owen-scrambled Sobol) and its uniform emitter choice. The native
   scenes reach Mitsuba through :func:`to_mitsuba`, which hands it torchrt's own triangles,
   spheres, materials, emitters and camera.

Run: ``python benchmarks/bench_paths.py [--quick] [--out benchmarks/RESULTS.md]``. Needs
``pip install mitsuba`` and, for the LLVM variant, a libLLVM >= 16 (see benchmarks/_mitsuba.py).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torchrt
from benchmarks._mitsuba import best_variant, import_mitsuba
from torchrt.scene.builtin import load_builtin

ROOT = Path(__file__).resolve().parents[1]


def to_mitsuba(mi: Any, scene: torchrt.Scene, spp: int, max_depth: int, sampler: str = "independent") -> dict:
    """A Mitsuba 3 scene dict of a torchrt scene (diffuse materials, area/point/constant emitters).

    Meshes are written as PLY files (face normals unless the mesh has vertex normals) to a
    temporary folder; spheres stay analytic; the camera keeps torchrt's ``world_from_camera``.

    Raises:
        ValueError: a material or emitter this exporter does not translate.
    """
    import trimesh

    tmp = Path(tempfile.mkdtemp(prefix="torchrt-mi-"))
    cam = scene.camera
    out: dict[str, Any] = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": max_depth},
        "sensor": {
            "type": "perspective", "fov": cam.fov, "fov_axis": cam.fov_axis,
            "to_world": mi.ScalarTransform4f(cam.world_from_camera.tolist()),
            "film": {"type": "hdrfilm", "width": cam.width, "height": cam.height, "rfilter": {"type": "box"},
                     "pixel_format": "rgb"},
            "sampler": {"type": sampler, "sample_count": spp},
        },
    }  # fmt: skip
    for i, (shape, mat, emitter) in enumerate(zip(scene.shapes, scene.materials, scene.shape_emitters, strict=True)):
        bsdf: dict[str, Any] = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.5, 0.5, 0.5]}}
        if mat is not None:
            if mat.type != "diffuse":
                raise ValueError(f"shape {shape.name}: material {mat.type!r} is not exported")
            bsdf["reflectance"]["value"] = mat.params["reflectance"].tolist()
        if shape.kind == "sphere":
            d: dict[str, Any] = {"type": "sphere", "center": shape.center.tolist(), "radius": shape.radius}
        else:
            path = tmp / f"shape{i}.ply"
            trimesh.Trimesh(shape.vertices.double().numpy(), shape.faces.numpy(), process=False).export(path)
            d = {"type": "ply", "filename": str(path), "face_normals": shape.normals is None}
        d["bsdf"] = bsdf
        if emitter is not None:
            d["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": emitter.params["radiance"].tolist()}}
        out[f"shape{i}"] = d
    for j, e in enumerate(scene.emitters):
        if e.type == "point":
            out[f"light{j}"] = {"type": "point", "position": e.params["position"].tolist(),
                                "intensity": {"type": "rgb", "value": e.params["intensity"].tolist()}}  # fmt: skip
        elif e.type == "constant":
            out[f"light{j}"] = {"type": "constant", "radiance": {"type": "rgb", "value": e.params["radiance"].tolist()}}
        else:
            raise ValueError(f"emitter {e.type!r} is not exported")
    return out


def _mi_render(mi: Any, scene: Any, spp: int, seed: int = 0) -> tuple[torch.Tensor, float]:
    t0 = time.perf_counter()
    img = mi.render(scene, spp=spp, seed=seed)
    arr = torch.as_tensor(img.numpy())  # forces evaluation
    return arr.permute(2, 0, 1)[None, :3].float(), time.perf_counter() - t0


def _tr_render(scene: torchrt.Scene, spp: int, seed: int = 0, **options: Any) -> tuple[torch.Tensor, float]:
    t0 = time.perf_counter()
    img = torchrt.render(scene, spp=spp, seed=seed, **options)["color"]
    return img, time.perf_counter() - t0


def rel_mse(img: torch.Tensor, ref: torch.Tensor, eps: float = 0.01) -> float:
    """Mean of ``(img - ref)^2 / (ref^2 + eps)`` over pixels and channels."""
    return float(((img - ref) ** 2 / (ref**2 + eps)).mean())


@contextmanager
def stage_time() -> Iterator[dict[str, float]]:
    """Seconds spent in the fused path kernel (``NativePath._trace``), the camera rays (``Shader.__call__`` less
    the kernel) and the film (``Accumulator.add``) while the block runs."""
    from torchrt.film.accumulator import Accumulator
    from torchrt.integrators.native_path import NativePath
    from torchrt.rendering.shading import Shader

    owners = {"_trace": NativePath, "__call__": Shader, "add": Accumulator}
    spent = dict.fromkeys(owners, 0.0)
    originals = {name: getattr(owner, name) for name, owner in owners.items()}

    def timed(name: str) -> Any:
        def call(self: Any, *a: Any, **k: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return originals[name](self, *a, **k)
            finally:
                spent[name] += time.perf_counter() - t0

        return call

    for name, owner in owners.items():
        setattr(owner, name, timed(name))
    try:
        yield spent
    finally:
        for name, fn in originals.items():
            setattr(owners[name], name, fn)


def throughput(mi: Any, quick: bool) -> list[str]:
    res = 128 if quick else 256
    rows = [
        "| max depth | torchrt Msamples/s | Mitsuba Msamples/s | ratio | torchrt time in path kernel / rest of the "
        "shader / film / other |",
        "|---:|---:|---:|---:|---:|",
    ]
    scene = torchrt.load_scene(ROOT / "scenes" / "cornell_box.xml", res=res)
    for depth in (5, 8):
        spp = 4 if quick else 16
        opts = {"max_depth": depth, "sampler": "independent"}  # Mitsuba's sampler here
        _tr_render(scene, 1, **opts)
        _tr_render(scene, 2, **opts)
        _, t_tr = _tr_render(scene, spp, **opts)
        with stage_time() as spent:
            _, t_prof = _tr_render(scene, spp, **opts)
        mscene = mi.load_dict(to_mitsuba(mi, scene, spp, depth))
        _mi_render(mi, mscene, spp)
        mi_spp = 4 * spp
        _, t_mi = _mi_render(mi, mscene, mi_spp, seed=1)
        a, b = res * res * spp / t_tr / 1e6, res * res * mi_spp / t_mi / 1e6
        parts = [spent["_trace"], spent["__call__"] - spent["_trace"], spent["add"]]
        parts.append(t_prof - sum(parts))
        share = " / ".join(f"{x / t_prof:.0%}" for x in parts)
        rows.append(f"| {depth} | {a:.3f} | {b:.2f} | {a / b:.1%} | {share} |")
        print(rows[-1], flush=True)
    return rows


def mitsuba_at_budget(mi: Any, ms: Any, budget: float, seed: int = 7) -> tuple[torch.Tensor, int, float]:
    """Mitsuba's image of ``ms`` at the spp whose render takes about ``budget`` seconds: ``(image, spp, seconds)``.

    Mitsuba's time is not linear in spp (a fixed part per render, tracing its render loop, which a scene of
    1,000 emitter instances makes long; and a per-sample part that grows with the wavefront), so the spp is
    found by a few secant steps on measured renders (the kernel compiled before the first), until the time
    is within 15% of the budget.
    """
    _mi_render(mi, ms, 16)
    _, t16 = _mi_render(mi, ms, 16, seed=5)
    spp = max(1, int(16 * budget / max(t16, 1e-9)))
    for _ in range(5):
        spp = min(spp, 1 << 14)
        img, t = _mi_render(mi, ms, spp, seed=seed)
        if abs(t / budget - 1) < 0.15 or spp == 1 << 14:
            break
        spp = max(1, int(spp * budget / max(t, 1e-9)))
    return img, spp, t


def equal_time(mi: Any, quick: bool) -> list[str]:
    res = (64, 48) if quick else (128, 96)
    cases = {
        "cornell_box": lambda: torchrt.load_scene(ROOT / "scenes" / "cornell_box.xml", res=res[0]),
        "two_sphere_lights": lambda: load_builtin("two_sphere_lights", resolution=res),
        "many_lights (1,000)": lambda: load_builtin("many_lights", count=1000, resolution=res),
    }
    seeds = (3, 4, 5)
    rows = [f"Each relMSE is the mean over {len(seeds)} seeds; the reference is the mean of two Mitsuba renders "
            "of independent seeds, and the floor is what its own noise adds to every relMSE "
            "(relMSE(ref_a, ref_b) / 4).", "",
            "| scene | time s | torchrt spp | torchrt relMSE | Mitsuba sampler, spp (time s) | Mitsuba relMSE | "
            "Mitsuba / torchrt error | the same, per unit time | reference floor |",
            "|---|---:|---:|---:|---|---:|---:|---:|---:|"]  # fmt: skip
    depth = 5
    for name, make in cases.items():
        scene = make()
        ref_scene = mi.load_dict(to_mitsuba(mi, scene, 16, depth))
        ref_spp = 1024 if quick else 8192
        ref_a, _ = _mi_render(mi, ref_scene, ref_spp, seed=99)
        ref_b, _ = _mi_render(mi, ref_scene, ref_spp, seed=98)
        ref, floor = (ref_a + ref_b) / 2, rel_mse(ref_a, ref_b) / 4
        opts = {"max_depth": depth, "sampler": "sobol", "light_sampler": "bvh"}
        _tr_render(scene, 2, **opts)
        mitsuba = {sampler: mi.load_dict(to_mitsuba(mi, scene, 16, depth, sampler))
                   for sampler in ("independent", "multijitter")}  # fmt: skip
        for tr_spp in (16,) if quick else (64, 256):
            runs = [_tr_render(scene, tr_spp, seed=seed, **opts) for seed in seeds]
            t = sum(r[1] for r in runs) / len(runs)
            e_tr = sum(rel_mse(r[0], ref) for r in runs) / len(runs)
            best = None
            for sampler, ms in mitsuba.items():
                _, spp, _ = mitsuba_at_budget(mi, ms, t)
                m_runs = [_mi_render(mi, ms, spp, seed=10 + seed) for seed in seeds]
                err = sum(rel_mse(r[0], ref) for r in m_runs) / len(m_runs)
                tm = sum(r[1] for r in m_runs) / len(m_runs)
                if best is None or err < best[2]:
                    best = (sampler, spp, err, tm)
            assert best is not None
            rows.append(f"| {name} | {t:.2f} | {tr_spp} | {e_tr:.5f} | {best[0]}, {best[1]} ({best[3]:.2f}) | "
                        f"{best[2]:.5f} | {best[2] / e_tr:.2f} | {best[2] * best[3] / (e_tr * t):.2f} | "
                        f"{floor:.5f} |")  # fmt: skip
            print(rows[-1], flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--variant", default=None, help="Mitsuba variant (default: llvm_ad_rgb if it runs here)")
    ap.add_argument("--out", type=Path, help="append the tables to this markdown file")
    args = ap.parse_args()
    os.environ.setdefault("TORCHRT_COMPILE", "auto")
    variant = args.variant or best_variant()
    mi = import_mitsuba(variant)
    head = (f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch "
            f"{torch.__version__} ({torch.get_num_threads()} threads), Mitsuba {mi.__version__} {variant}.")  # fmt: skip
    print(head, flush=True)
    lines = ["### Path samples per second, Cornell box", "", head, "", *throughput(mi, args.quick), "",
             "### Equal-time error (relMSE, eps 0.01, max depth 5)", "", *equal_time(mi, args.quick)]  # fmt: skip
    text = "\n".join(lines)
    print(text)
    if args.out:
        with args.out.open("a") as f:
            f.write("\n" + text + "\n")


if __name__ == "__main__":
    main()
