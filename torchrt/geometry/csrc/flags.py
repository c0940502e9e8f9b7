"""Compiler flags of the native kernel (ray and light BVH queries), shared by setup.py and the run-time build.

No imports: setup.py executes this file in the build environment, where torchrt's dependencies
may be missing.

``-ffp-contract=off`` is part of the kernel's exactness contract (no fused multiply-add, so every
rounding is the tensor code's); ``-ffast-math`` must never be added.
"""

SOURCE = "rays.cpp"
#: Compiled into the same library: the light BVH queries; headers every source may include.
EXTRA_SOURCES = ["light_bvh.cpp"]
HEADERS = ["shared.h"]
COMPILE_ARGS = ["-O3", "-std=c++17", "-ffp-contract=off", "-fno-math-errno", "-fvisibility=hidden"]
#: Tried first and dropped when the compiler refuses it (then the portable code path is built).
NATIVE_ARCH_ARGS = ["-march=native"]
LINK_ARGS = ["-lpthread"]
