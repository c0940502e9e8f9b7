"""Toolchain comparison for the native ray kernel: plain C++ (the choice) beside Numba and Warp.

Measured on the bunny's bounce-in rays (every ray hits), closest hit, one thread and all threads:

* the C++ kernel as torchrt ships it (BVH8, ``torchrt.geometry.native`` in ``torchrt.native``'s library), and that library's compile time;
* a Numba port of the binary traversal with the same watertight test (float64 edge functions),
  ``@njit(parallel=True, fastmath=False)``: its first-call compile time, its throughput, and
  whether its results equal the C++ kernel's;
* NVIDIA Warp: import and first-kernel compile time on the CPU (a traversal was not ported).

Numba and Warp are not dependencies of torchrt: ``pip install numba warp-lang`` first; a missing
one is reported as such. Run: ``python benchmarks/bench_toolchain.py [--out benchmarks/RESULTS.md]``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from bench_rays import camera_for, load_meshes, machine, make_rays, time_best, write_section

from torchrt import Scene, native
from torchrt.native import build


def cpp_compile_seconds() -> float:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        err = build.compile_library(native.spec(), Path(tmp) / "kernels.so")
        if err:
            raise RuntimeError(err)
        return time.perf_counter() - t0


NUMBA_SOURCE = '''
import numpy as np
from numba import njit, prange

G2 = np.float32(2 * 2.0**-24 / (1 - 2 * 2.0**-24))
G3 = np.float32(3 * 2.0**-24 / (1 - 3 * 2.0**-24))
G5 = np.float32(5 * 2.0**-24 / (1 - 5 * 2.0**-24))
FAR = np.float32(1 + 2 * 3 * 2.0**-24 / (1 - 3 * 2.0**-24))


@njit(fastmath=False, cache=False, inline="always")
def tri(o, kx, ky, kz, sx, sy, sz, v, tmin, tmax):
    x = np.empty(3, np.float32); y = np.empty(3, np.float32); z = np.empty(3, np.float32)
    for i in range(3):
        a0 = v[3 * i] - o[0]; a1 = v[3 * i + 1] - o[1]; a2 = v[3 * i + 2] - o[2]
        a = (a0, a1, a2)
        x[i] = np.float32(a[kx] + a[kz] * sx); y[i] = np.float32(a[ky] + a[kz] * sy); z[i] = np.float32(a[kz] * sz)
    e0 = np.float64(x[1]) * y[2] - np.float64(y[1]) * x[2]
    e1 = np.float64(x[2]) * y[0] - np.float64(y[2]) * x[0]
    e2 = np.float64(x[0]) * y[1] - np.float64(y[0]) * x[1]
    if (e0 < 0 or e1 < 0 or e2 < 0) and (e0 > 0 or e1 > 0 or e2 > 0):
        return False, np.float32(0), np.float32(0), np.float32(0)
    det = e0 + e1 + e2
    if det == 0:
        return False, np.float32(0), np.float32(0), np.float32(0)
    inv = 1.0 / det
    t = np.float32((e0 * z[0] + e1 * z[1] + e2 * z[2]) * inv)
    if not (t > tmin and t < tmax):
        return False, np.float32(0), np.float32(0), np.float32(0)
    mz = max(abs(z[0]), abs(z[1]), abs(z[2])); mx = max(abs(x[0]), abs(x[1]), abs(x[2]))
    my = max(abs(y[0]), abs(y[1]), abs(y[2]))
    dz = G3 * mz; dx = G5 * (mx + mz); dy = G5 * (my + mz)
    de = np.float32(2) * (G2 * mx * my + dy * mx + dx * my)
    me = np.float32(max(abs(e0), abs(e1), abs(e2)))
    dt = np.float32(3) * (G3 * me * mz + de * mz + dz * me) * np.float32(abs(inv))
    if not (t > dt):
        return False, np.float32(0), np.float32(0), np.float32(0)
    return True, t, np.float32(e1 * inv), np.float32(e2 * inv)


@njit(fastmath=False, cache=False, inline="always")
def near_of(o, inv, b, tmin, far_limit):
    nr = -np.inf; fr = np.inf
    for a in range(3):
        t0 = (b[a] - o[a]) * inv[a]; t1 = (b[3 + a] - o[a]) * inv[a]
        nr = max(nr, min(t0, t1)); fr = min(fr, max(t0, t1))
    fr = np.float32(fr * FAR); nr = max(nr, tmin); fr = min(fr, far_limit)
    return nr <= fr, np.float32(nr)


@njit(parallel=True, fastmath=False, cache=False)
def trace(bounds, first, count, prims, ids, O, D, out_t, out_id):
    n = O.shape[0]
    for i in prange(n):
        o = O[i]; d = D[i]
        inv = np.empty(3, np.float32)
        for a in range(3):
            iv = np.float32(1) / d[a]
            inv[a] = min(max(iv, np.float32(-3.4028235e38)), np.float32(3.4028235e38))
        ad = np.abs(d); kz = 0
        if ad[1] > ad[0]: kz = 1
        if ad[2] > ad[kz]: kz = 2
        kx = (kz + 1) % 3; ky = (kx + 1) % 3
        sz = np.float32(1) / d[kz]; sx = -d[kx] * sz; sy = -d[ky] * sz
        best_t = np.float32(np.inf); best_k = np.float32(np.inf); best_id = np.int64(2**62)
        stack = np.empty(128, np.int64); nstack = np.empty(128, np.float32); sp = 0
        cur = 0; cur_near = np.float32(-np.inf)
        while True:
            if count[cur] > 0:
                f0 = first[cur]
                for j in range(f0, f0 + count[cur]):
                    h, t, u, v = tri(o, kx, ky, kz, sx, sy, sz, prims[j], np.float32(0), np.float32(np.inf))
                    if h:
                        k = max(t, cur_near)
                        if k < best_k or (k == best_k and ids[j] < best_id):
                            best_t = t; best_k = k; best_id = ids[j]
            else:
                l = first[cur]
                hl, nl = near_of(o, inv, bounds[l], np.float32(0), best_k)
                hr, nr = near_of(o, inv, bounds[l + 1], np.float32(0), best_k)
                if hl and hr:
                    if nr < nl:
                        stack[sp] = l; nstack[sp] = nl; sp += 1; cur = l + 1; cur_near = nr
                    else:
                        stack[sp] = l + 1; nstack[sp] = nr; sp += 1; cur = l; cur_near = nl
                    continue
                if hl:
                    cur = l; cur_near = nl
                    continue
                if hr:
                    cur = l + 1; cur_near = nr
                    continue
            found = False
            while sp > 0:
                sp -= 1
                if nstack[sp] > best_k:
                    continue
                cur = stack[sp]; cur_near = nstack[sp]; found = True
                break
            if not found:
                break
        out_t[i] = best_t if best_id != 2**62 else np.float32(np.inf)
        out_id[i] = best_id if best_id != 2**62 else -1
'''


def numba_case(scene: Scene, o: torch.Tensor, d: torch.Tensor, repeats: int) -> dict:
    try:
        import numba
    except ImportError:
        return {"available": False}
    t0 = time.perf_counter()
    scope: dict = {}
    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as f:
        f.write(NUMBA_SOURCE)
    sys.path.insert(0, str(Path(f.name).parent))
    mod = __import__(Path(f.name).stem)
    import_s = time.perf_counter() - t0
    data = scene.traversal_data
    args = [x.numpy() for x in (data.bounds, data.first, data.count, data.prims, data.prim_id)]
    on, dn = o.numpy(), d.numpy()
    out_t, out_id = np.empty(len(on), np.float32), np.empty(len(on), np.int64)
    t0 = time.perf_counter()
    mod.trace(*args, on[:16], dn[:16], out_t[:16], out_id[:16])
    compile_s = time.perf_counter() - t0
    rates = {}
    for threads in (1, torch.get_num_threads()):
        numba.set_num_threads(threads)
        best = time_best(lambda: mod.trace(*args, on, dn, out_t, out_id), repeats)
        rates[threads] = len(on) / best / 1e6
    scope.update(available=True, version=numba.__version__, import_s=import_s, compile_s=compile_s, rates=rates)
    t, pid, _ = scene.native_accel.closest(o, d, torch.zeros(1), torch.full((1,), float("inf")))
    scope["exact"] = bool(np.array_equal(out_id, pid.numpy()) and np.array_equal(out_t, t.numpy()))
    return scope


def warp_case() -> dict:
    code = (
        "import time; t0 = time.perf_counter(); import warp as wp; wp.init(); t1 = time.perf_counter()\n"
        "@wp.kernel\ndef k(a: wp.array(dtype=float)):\n    i = wp.tid(); a[i] = a[i] * 2.0\n"
        "a = wp.zeros(16, dtype=float, device='cpu'); t2 = time.perf_counter()\n"
        "wp.launch(k, dim=16, inputs=[a], device='cpu'); wp.synchronize(); t3 = time.perf_counter()\n"
        "print(wp.__version__, t1 - t0, t3 - t2)\n"
    )
    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "warp_probe.py"  # Warp refuses kernels defined in exec()'d strings
        script.write_text(code)
        env = {"WARP_CACHE_PATH": tmp, "PATH": "/usr/bin:/bin", "HOME": tmp}
        done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, check=False)
    if done.returncode != 0:
        return {"available": False, "why": (done.stderr.strip().splitlines() or ["?"])[-1]}
    version, import_s, first = done.stdout.split()[-3:]
    return {"available": True, "version": version, "import_s": float(import_s), "compile_s": float(first)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    print(machine())
    _, v, f = load_meshes(True)[0]
    scene = Scene(accel="native")
    scene.add_mesh(torch.from_numpy(v), torch.from_numpy(f))
    o, d = make_rays(scene, camera_for(v, 512))["bounce-in"]
    acc = scene.native_accel
    b0, b1 = torch.zeros(1), torch.full((1,), float("inf"))
    threads = torch.get_num_threads()
    cpp = {}
    for k in (1, threads):
        torch.set_num_threads(k)
        cpp[k] = len(o) / time_best(lambda: acc.closest(o, d, b0, b1), args.repeats) / 1e6
    torch.set_num_threads(threads)
    cpp_s = cpp_compile_seconds()
    nb = numba_case(scene, o, d, args.repeats)
    wp = warp_case()
    rows = [
        "| toolchain | compile (first use) s | import s | bounce-in closest Mrays/s, 1 thread | all threads "
        "| equals the tensor path |",
        "|---|---:|---:|---:|---:|---|",
        f"| C++17, g++ -O3 -march=native (BVH8, shipped) | {cpp_s:.1f} (at `make setup`) | 0 | {cpp[1]:.2f} | "
        f"{cpp[threads]:.2f} | yes (tests) |",
    ]
    if nb["available"]:
        rows.append(
            f"| Numba {nb['version']} (binary tree, same test) | {nb['compile_s']:.1f} (every new process) | "
            f"{nb['import_s']:.1f} | {nb['rates'][1]:.2f} | {nb['rates'][threads]:.2f} | "
            f"{'yes' if nb['exact'] else 'no'} |"
        )
    else:
        rows.append("| Numba | not installed | - | - | - | - |")
    if wp["available"]:
        rows.append(
            f"| Warp {wp['version']} (a 1-line kernel, CPU) | {wp['compile_s']:.1f} (cached per kernel) | "
            f"{wp['import_s']:.1f} | not ported | - | - |"
        )
    else:
        rows.append(f"| Warp | unavailable: {wp.get('why', '')} | - | - | - | - |")
    text = "\n".join(rows)
    print(text)
    if args.out:
        write_section(args.out, "toolchain", "Toolchain of the native kernel", args, text,
                      command="", options=f"bunny bounce-in rays, {len(o):,} rays, best of {args.repeats}",
                      script="bench_toolchain.py")  # fmt: skip


if __name__ == "__main__":
    main()
