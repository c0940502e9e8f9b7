"""Builds the native ray kernel (torchrt/geometry/csrc/rays.cpp) as torchrt/geometry/_rays*.so.

Everything else about the package is in pyproject.toml. The library has a C ABI and no Python or
torch headers; torchrt loads it with ctypes (torchrt/geometry/native.py). The build is optional:
without a C++ compiler the install still succeeds and torchrt uses the tensor traversal, or
builds the kernel into its cache at first use.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

CSRC = Path("torchrt/geometry/csrc")
FLAGS: dict[str, object] = {}
exec((CSRC / "flags.py").read_text(), FLAGS)  # constants only


def source_hash() -> str:
    """The build identity torchrt checks at load time (torchrt.geometry.native.source_hash)."""
    h = hashlib.sha256((CSRC / str(FLAGS["SOURCE"])).read_bytes())
    h.update(repr([FLAGS["COMPILE_ARGS"], FLAGS["NATIVE_ARCH_ARGS"], FLAGS["LINK_ARGS"]]).encode())
    return h.hexdigest()[:16]


class BuildNative(build_ext):
    """Compiles with the host's instruction set when the compiler accepts it, else portably."""

    def build_extension(self, ext: Extension) -> None:
        """Build ``ext``, first with the host-specific flags."""
        base = list(ext.extra_compile_args)
        try:
            ext.extra_compile_args = base + list(FLAGS["NATIVE_ARCH_ARGS"])  # type: ignore[call-overload]
            super().build_extension(ext)
        except Exception:
            ext.extra_compile_args = base
            super().build_extension(ext)


setup(
    ext_modules=[
        Extension(
            "torchrt.geometry._rays",
            sources=[str(CSRC / str(FLAGS["SOURCE"]))],
            language="c++",
            extra_compile_args=list(FLAGS["COMPILE_ARGS"]),  # type: ignore[call-overload]
            extra_link_args=list(FLAGS["LINK_ARGS"]),  # type: ignore[call-overload]
            define_macros=[("TRT_SOURCE_HASH", f'"{source_hash()}"')],
            optional=True,
        )
    ],
    cmdclass={"build_ext": BuildNative},
)
