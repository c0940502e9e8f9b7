"""The source and flags of the denoisers' native kernels (``denoise/_filters*.so``).

Plain constants, no imports: ``setup.py`` and ``denoise.native`` read this file by path through
:func:`torchrt.native.build.load_spec`. ``-fno-trapping-math`` lets the compiler turn the tap
loops' selects into vector blends (it changes no result here).
"""

NAME = "filters"
ROOT = "."
SOURCES = ["filters.cpp"]
HEADERS: list[str] = []
INCLUDE_DIRS: list[str] = []
COMPILE_ARGS = ["-O3", "-std=c++17", "-fno-math-errno", "-fno-trapping-math", "-fvisibility=hidden"]
#: Tried first, in order, then the portable build: 512-bit vectors where the host has them (the tap
#: loops run about 15% faster than with 256-bit ones), then plain -march=native.
NATIVE_ARGS = [["-march=native", "-mprefer-vector-width=512"], ["-march=native"]]
LINK_ARGS = ["-lpthread"]
HASH_MACRO = "DN_SOURCE_HASH"
