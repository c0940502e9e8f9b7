"""Builds the native kernels and copies scenes/ into the package.

The kernels: torchrt's native library (the sources torchrt/native/sources.py lists: ray queries,
light BVH, shading; as torchrt/native/_kernels*.so) and the denoisers' filters
(denoise/csrc/filters.cpp, as denoise/_filters*.so). Everything else about the
package is in pyproject.toml. The libraries have a C ABI and no Python or torch headers; they are
loaded with ctypes (torchrt/native, denoise/native.py); how they are named, hashed and checked against
the CPU is torchrt/native/build.py's, which this file loads by path. The builds are optional: without
a C++ compiler the install still succeeds and the tensor code runs, or the kernels are built into
the cache at first use.

The scene copy (torchrt/_scenes) is what a non-editable install (a wheel) reads; a checkout or an
editable install reads scenes/ directly (torchrt/scene/data.py).
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py


def _load_build_module():
    """torchrt/native/build.py, loaded by path (torch and torchrt are not importable here)."""
    spec = importlib.util.spec_from_file_location("torchrt_native_build", "torchrt/native/build.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


BUILD = _load_build_module()
#: extension name -> the constants file that describes its library (torchrt.native.build.load_spec)
KERNELS = {
    "torchrt.native._kernels": Path("torchrt/native/sources.py"),
    "denoise._filters": Path("denoise/csrc/flags.py"),
}
SCENES = Path("scenes")
#: Where the wheel carries the scenes, relative to its root (torchrt.scene.data.PACKAGED_SCENES).
PACKAGED_SCENES = Path("torchrt/_scenes")


def _rel(path: Path) -> str:
    return os.path.relpath(path, Path.cwd())


class BuildNative(build_ext):
    """Compiles with the host's instruction set when the compiler accepts it, else portably.

    Each built library gets its build record beside it (``torchrt.native.build.write_build_info``:
    its hash and the CPU extensions it needs), which the loaders check before opening it.
    """

    def build_extension(self, ext: Extension) -> None:
        """Build ``ext``, first with the host-specific flags, and write its build record."""
        spec = BUILD.load_spec(KERNELS[ext.name])
        variants = BUILD.arch_variants(spec)
        for i, arch in enumerate(variants):
            want = BUILD.source_hash(spec, arch)
            ext.extra_compile_args = [*spec.compile_args, *arch]
            ext.define_macros = [(spec.hash_macro, f'"{want}"')]
            try:
                super().build_extension(ext)
            except Exception:
                if i == len(variants) - 1:
                    raise
                continue
            built = Path(self.get_ext_fullpath(ext.name))
            BUILD.write_build_info(built, want, arch)
            if getattr(self, "editable_mode", False) or self.inplace:  # the library is copied into the source tree
                BUILD.write_build_info(Path(*ext.name.split(".")[:-1]) / built.name, want, arch)
            return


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
    spec = BUILD.load_spec(KERNELS[name])
    return Extension(
        name,
        sources=[_rel(spec.root / s) for s in spec.sources],
        depends=[_rel(spec.root / h) for h in spec.headers],
        include_dirs=[_rel(spec.root / d) for d in spec.include_dirs],
        language="c++",
        extra_compile_args=list(spec.compile_args),
        extra_link_args=list(spec.link_args),
        optional=True,
    )


setup(
    ext_modules=[extension(name) for name in KERNELS],
    cmdclass={"build_ext": BuildNative, "build_py": BuildPyWithScenes},
)
