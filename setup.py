"""Builds the native kernels and copies scenes/ into the package.

The kernels: the ray queries (torchrt/geometry/csrc/rays.cpp, as torchrt/geometry/_rays*.so) and the
denoisers' filters (denoise/csrc/filters.cpp, as denoise/_filters*.so). Everything else about the
package is in pyproject.toml. The libraries have a C ABI and no Python or torch headers; they are
loaded with ctypes (torchrt/geometry/native.py, denoise/native.py). The builds are optional: without
a C++ compiler the install still succeeds and the tensor code runs, or the kernels are built into
the cache at first use.

The scene copy (torchrt/_scenes) is what a non-editable install (a wheel) reads; a checkout or an
editable install reads scenes/ directly (torchrt/scene/data.py).
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py

#: extension name -> (its csrc folder, the macro that carries its source hash)
KERNELS = {
    "torchrt.geometry._rays": (Path("torchrt/geometry/csrc"), "TRT_SOURCE_HASH"),
    "denoise._filters": (Path("denoise/csrc"), "DN_SOURCE_HASH"),
}
SCENES = Path("scenes")
#: Where the wheel carries the scenes, relative to its root (torchrt.scene.data.PACKAGED_SCENES).
PACKAGED_SCENES = Path("torchrt/_scenes")


def flags(csrc: Path) -> dict[str, object]:
    """The constants of ``csrc/flags.py``."""
    scope: dict[str, object] = {}
    exec((csrc / "flags.py").read_text(), scope)  # constants only
    return scope


def source_hash(csrc: Path) -> str:
    """The build identity checked at load time (``source_hash`` in torchrt.geometry.native and denoise.native)."""
    f = flags(csrc)
    h = hashlib.sha256()
    for name in source_files(f):
        h.update((csrc / name).read_bytes())
    h.update(repr([f["COMPILE_ARGS"], f["NATIVE_ARCH_ARGS"], f["LINK_ARGS"]]).encode())
    return h.hexdigest()[:16]


def source_files(f: dict[str, object]) -> list[str]:
    """The sources and headers of a kernel, in the order its hash reads them (``SOURCE`` first)."""
    return [str(f["SOURCE"]), *f.get("EXTRA_SOURCES", []), *f.get("HEADERS", [])]  # type: ignore[misc]


class BuildNative(build_ext):
    """Compiles with the host's instruction set when the compiler accepts it, else portably."""

    def build_extension(self, ext: Extension) -> None:
        """Build ``ext``, first with the host-specific flags."""
        base = list(ext.extra_compile_args)
        f = flags(KERNELS[ext.name][0])
        alternatives = [a for a in (f["NATIVE_ARCH_ARGS"], f.get("FALLBACK_ARCH_ARGS"), []) if a is not None]
        for i, arch in enumerate(alternatives):
            ext.extra_compile_args = base + list(arch)  # type: ignore[call-overload]
            try:
                super().build_extension(ext)
                return
            except Exception:
                if i == len(alternatives) - 1:
                    raise


class BuildPyWithScenes(build_py):
    """The usual package build, plus a copy of scenes/ as torchrt/_scenes in the build folder."""

    def run(self) -> None:
        """Build the packages, then copy the scene files next to them."""
        super().run()
        if SCENES.is_dir() and not self.editable_mode:
            target = Path(self.build_lib) / PACKAGED_SCENES
            shutil.copytree(SCENES, target, dirs_exist_ok=True, ignore=shutil.ignore_patterns("__pycache__"))


def extension(name: str) -> Extension:
    """The optional C++ extension ``name`` of :data:`KERNELS`."""
    csrc, macro = KERNELS[name]
    f = flags(csrc)
    return Extension(
        name,
        sources=[str(csrc / str(f["SOURCE"])), *(str(csrc / x) for x in f.get("EXTRA_SOURCES", []))],  # type: ignore[attr-defined]
        depends=[str(csrc / x) for x in f.get("HEADERS", [])],  # type: ignore[attr-defined]
        language="c++",
        extra_compile_args=list(f["COMPILE_ARGS"]),  # type: ignore[call-overload]
        extra_link_args=list(f["LINK_ARGS"]),  # type: ignore[call-overload]
        define_macros=[(macro, f'"{source_hash(csrc)}"')],
        optional=True,
    )


setup(
    ext_modules=[extension(name) for name in KERNELS],
    cmdclass={"build_ext": BuildNative, "build_py": BuildPyWithScenes},
)
