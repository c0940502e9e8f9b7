"""Builds the native ray kernel as torchrt/geometry/_rays*.so and copies scenes/ into the package.

The kernel's source is torchrt/geometry/csrc/rays.cpp; the scenes land in torchrt/_scenes.

Everything else about the package is in pyproject.toml. The library has a C ABI and no Python or
torch headers; torchrt loads it with ctypes (torchrt/geometry/native.py). The build is optional:
without a C++ compiler the install still succeeds and torchrt uses the tensor traversal, or
builds the kernel into its cache at first use.

The scene copy is what a non-editable install (a wheel) reads; a checkout or an editable install
reads scenes/ directly (torchrt/scene/data.py).
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py

CSRC = Path("torchrt/geometry/csrc")
SCENES = Path("scenes")
#: Where the wheel carries the scenes, relative to its root (torchrt.scene.data.PACKAGED_SCENES).
PACKAGED_SCENES = Path("torchrt/_scenes")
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


class BuildPyWithScenes(build_py):
    """The usual package build, plus a copy of scenes/ as torchrt/_scenes in the build folder."""

    def run(self) -> None:
        """Build the packages, then copy the scene files next to them."""
        super().run()
        if SCENES.is_dir() and not self.editable_mode:
            target = Path(self.build_lib) / PACKAGED_SCENES
            shutil.copytree(SCENES, target, dirs_exist_ok=True, ignore=shutil.ignore_patterns("__pycache__"))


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
    cmdclass={"build_ext": BuildNative, "build_py": BuildPyWithScenes},
)
