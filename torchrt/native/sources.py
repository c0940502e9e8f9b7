"""The sources and flags of torchrt's native library (``torchrt/native/_kernels*.so``).

Plain constants, no imports: ``setup.py`` and :mod:`torchrt.native.build` read this file by path
(:func:`torchrt.native.build.load_spec`). Paths are relative to ``ROOT``, the ``torchrt`` folder;
each package keeps its C++ beside its Python (``geometry/csrc``, ``lights/csrc``, ...), and this
library links them, so that the path tracer's kernel calls the ray traversal and the light BVH
directly.

The per-lane shading code (samplers, surfaces, materials, lights) lives in headers so that the path
tracer's kernel (``integrators/csrc/path.cpp``) and each package's own entry points (``*.cpp`` beside
them, for the staged path and the tests) inline the same functions.

``-ffp-contract=off`` is part of the kernels' exactness contract (no fused multiply-add, so every
rounding is the one the source spells, on every instruction set); ``-ffast-math`` must never be
added. ``-fno-trapping-math`` and ``-fno-math-errno`` change no result; they let the compiler turn
selects into vector blends and call no ``errno``-setting ``sqrt``. ``-fopenmp-simd`` reads the
``#pragma omp simd`` of the loops written to vectorize (no OpenMP runtime is linked).
"""

NAME = "kernels"
ROOT = ".."
SOURCES = [
    "native/csrc/pool.cpp",
    "geometry/csrc/rays.cpp",
    "lights/csrc/light_bvh.cpp",
    "sampling/csrc/samplers.cpp",
    "camera/csrc/camera.cpp",
    "scene/csrc/interaction.cpp",
    "materials/csrc/bsdf.cpp",
    "lights/csrc/lights.cpp",
    "integrators/csrc/path.cpp",
]
HEADERS = [
    "native/csrc/shared.h",
    "native/csrc/trt_math.h",
    "geometry/csrc/rays.h",
    "lights/csrc/light_bvh.h",
    "lights/csrc/lights.h",
    "sampling/csrc/samplers.h",
    "camera/csrc/camera.h",
    "scene/csrc/interaction.h",
    "materials/csrc/bsdf.h",
]
INCLUDE_DIRS = [
    "native/csrc", "geometry/csrc", "lights/csrc", "sampling/csrc", "camera/csrc", "scene/csrc", "materials/csrc",
]  # fmt: skip
COMPILE_ARGS = [
    "-O3", "-std=c++17", "-ffp-contract=off", "-fno-math-errno", "-fno-trapping-math", "-fvisibility=hidden",
    "-fopenmp-simd",
]  # fmt: skip
#: Tried first, in order, then the portable build (no instruction-set flag).
NATIVE_ARGS = [["-march=native"]]
LINK_ARGS = ["-lpthread"]
#: The macro through which the library reports its build hash (``trt_source_hash``).
HASH_MACRO = "TRT_SOURCE_HASH"
