"""Compiler flags of the denoisers' native kernels, shared by setup.py and the run-time fallback build.

No imports: setup.py executes this file in the build environment. ``-fno-trapping-math`` lets the
compiler turn the tap loops' selects into vector blends (it changes no result here).
"""

SOURCE = "filters.cpp"
COMPILE_ARGS = ["-O3", "-std=c++17", "-fno-math-errno", "-fno-trapping-math", "-fvisibility=hidden"]
#: Tried first and dropped when the compiler refuses it (then the portable code path is built).
NATIVE_ARCH_ARGS = ["-march=native"]
LINK_ARGS = ["-lpthread"]
