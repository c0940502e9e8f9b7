"""Compiler flags of the denoisers' native kernels, shared by setup.py and the run-time fallback build.

No imports: setup.py executes this file in the build environment. ``-fno-trapping-math`` lets the
compiler turn the tap loops' selects into vector blends (it changes no result here).
"""

SOURCE = "filters.cpp"
COMPILE_ARGS = ["-O3", "-std=c++17", "-fno-math-errno", "-fno-trapping-math", "-fvisibility=hidden"]
#: Tried first and dropped when the compiler refuses it (then the portable code path is built).
#: 512-bit vectors where the host has them: the tap loops run about 15% faster than with 256-bit ones.
NATIVE_ARCH_ARGS = ["-march=native", "-mprefer-vector-width=512"]
#: What is tried next, before the portable build (a compiler that knows -march=native but not the width).
FALLBACK_ARCH_ARGS = ["-march=native"]
LINK_ARGS = ["-lpthread"]
