"""How torchrt's native libraries are compiled, named, cached and found: one recipe for every caller.

``setup.py`` (at install time), :mod:`torchrt.native` (the kernels of the tracer) and
``denoise.native`` (the denoisers' filters) all build and find their libraries through this module,
so a library's identity is decided in one place:

* **What it is built from**: :func:`source_hash` digests the sources, headers, compiler and linker
  arguments and the instruction-set arguments, so a library built from other code or flags is
  never loaded.
* **Which CPU it needs**: a library built with ``-march=native`` runs only where the build host's
  instruction-set extensions exist. Every build writes a sidecar ``<library>.json`` (its hash and
  the extensions it may use, :func:`required_features`); :func:`find_library` refuses one whose
  extensions the host lacks *before* it is opened (opening it could already execute an
  instruction the CPU does not have: SIGILL, not an exception), and run-time builds are cached under
  a name that carries those extensions' digest, so machines with different CPUs can share one cache
  (a wheel or a network home) without loading each other's libraries.
* **Which instruction set**: ``-march=native`` by default; ``TORCHRT_NATIVE_ARCH=x86-64-v2`` (or any
  ``-march`` value) builds for that baseline instead, which is how CI tests the portable code path.

Standard library only: ``setup.py`` loads this file by path in an isolated build environment where
neither torch nor torchrt can be imported.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "LibrarySpec",
    "arch_variants",
    "build_info",
    "cache_dir",
    "compile_library",
    "find_library",
    "host_features",
    "load_spec",
    "required_features",
    "source_hash",
]

#: Bumped when the naming or the sidecar format changes (part of every hash).
RECIPE_VERSION = 2

#: cpuinfo flags that name instruction-set extensions a compiler may emit on its own (prefix match,
#: x86-64 then aarch64). Flags that only describe the CPU (``hypervisor``, ``constant_tsc``), and
#: extensions compilers use only through intrinsics (``xsaveopt``, ``rdrand``, ``clwb``), are left
#: out, so that two CPUs that differ only in those share a build.
_ISA_PREFIXES = (
    "sse", "ssse3", "avx", "fma", "f16c", "bmi", "abm", "lzcnt", "popcnt", "movbe", "adx", "aes", "pclmulqdq",
    "sha_ni", "gfni", "vaes", "vpclmulqdq", "amx", "xop", "tbm", "cx16", "lahf_lm",
    "asimd", "sve", "crc32", "atomics", "fphp", "dotprod", "i8mm", "bf16",
)  # fmt: skip
#: The extensions each x86-64 micro-architecture level guarantees (psABI levels), as cpuinfo names them.
_LEVELS = {
    "x86-64": frozenset({"sse", "sse2"}),
    "x86-64-v2": frozenset({"sse", "sse2", "cx16", "lahf_lm", "popcnt", "sse4_1", "sse4_2", "ssse3"}),
}
_LEVELS["x86-64-v3"] = _LEVELS["x86-64-v2"] | {"avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe"}
_LEVELS["x86-64-v4"] = _LEVELS["x86-64-v3"] | {"avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl"}


@dataclass(frozen=True)
class LibrarySpec:
    """One native library: its sources and how to compile them.

    Attributes:
        name: file stem of run-time builds (``kernels`` gives ``kernels-<hash>-<cpu>.so``).
        root: the folder ``sources``, ``headers`` and ``include_dirs`` are relative to.
        sources: C++ files compiled into the library.
        headers: headers they include (part of the hash).
        include_dirs: ``-I`` folders.
        compile_args: flags for every build (warnings, optimisation, floating-point contract).
        native_args: the host-specific flags tried first (``-march=native`` and companions); each
            tuple is tried in turn, then no instruction-set flag at all.
        link_args: linker flags.
        hash_macro: the macro through which the library reports its :func:`source_hash`.
    """

    name: str
    root: Path
    sources: tuple[str, ...]
    headers: tuple[str, ...]
    include_dirs: tuple[str, ...]
    compile_args: tuple[str, ...]
    native_args: tuple[tuple[str, ...], ...]
    link_args: tuple[str, ...]
    hash_macro: str


def load_spec(path: str | Path) -> LibrarySpec:
    """The :class:`LibrarySpec` a constants file describes (``NAME``, ``SOURCES``, ... relative to ``ROOT``).

    The file holds plain constants (no imports), so that ``setup.py`` can read it anywhere.
    """
    path = Path(path).resolve()
    scope: dict[str, object] = {}
    exec(path.read_text(), scope)  # constants only
    root = (path.parent / str(scope.get("ROOT", "."))).resolve()
    return LibrarySpec(
        name=str(scope["NAME"]), root=root,
        sources=tuple(scope["SOURCES"]), headers=tuple(scope.get("HEADERS", ())),  # type: ignore[arg-type]
        include_dirs=tuple(scope.get("INCLUDE_DIRS", ())),  # type: ignore[arg-type]
        compile_args=tuple(scope["COMPILE_ARGS"]),  # type: ignore[arg-type]
        native_args=tuple(tuple(a) for a in scope["NATIVE_ARGS"]),  # type: ignore[attr-defined]
        link_args=tuple(scope.get("LINK_ARGS", ())),  # type: ignore[arg-type]
        hash_macro=str(scope["HASH_MACRO"]),
    )  # fmt: skip


# ------------------------------------------------------------------------------------------ the host
def host_features() -> frozenset[str]:
    """The instruction-set extensions of this CPU, as ``/proc/cpuinfo`` names them (empty where unknown)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return frozenset()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() in ("flags", "Features"):
            return frozenset(f for f in value.split() if f.startswith(_ISA_PREFIXES) and f != "sse4a")
    return frozenset()


def arch_variants(spec: LibrarySpec) -> list[tuple[str, ...]]:
    """The instruction-set flags to try, in order: ``TORCHRT_NATIVE_ARCH`` when set, else the spec's, then none.

    ``TORCHRT_NATIVE_ARCH`` is ``native`` (the default) or a ``-march`` value such as ``x86-64-v2``.
    """
    arch = os.environ.get("TORCHRT_NATIVE_ARCH", "native").strip()
    if arch and arch != "native":
        return [(f"-march={arch}",), ()]
    return [*spec.native_args, ()]


def required_features(arch: Sequence[str], host: frozenset[str] | None = None) -> frozenset[str]:
    """The extensions a build with instruction-set flags ``arch`` may use.

    ``-march=native``: every extension of the build host. ``-march=x86-64-vN``: that level's. No flag:
    the compiler's baseline (none beyond the platform's).
    """
    host = host_features() if host is None else host
    for flag in arch:
        if flag.startswith("-march="):
            value = flag.split("=", 1)[1]
            if value == "native":
                return host
            return _LEVELS.get(value, host)
    return frozenset()


def _cpu_tag(features: frozenset[str]) -> str:
    return hashlib.sha256(" ".join(sorted(features)).encode()).hexdigest()[:8] if features else "generic"


def source_hash(spec: LibrarySpec, arch: Sequence[str] | None = None) -> str:
    """SHA-256 (16 hex digits) of the sources, headers and every flag: the identity of a build.

    ``arch`` defaults to the first of :func:`arch_variants`.
    """
    arch = tuple(arch_variants(spec)[0] if arch is None else arch)
    h = hashlib.sha256(f"recipe {RECIPE_VERSION} {platform.machine()}".encode())
    for name in (*spec.sources, *spec.headers):
        h.update(name.encode())
        h.update((spec.root / name).read_bytes())
    h.update(repr([spec.compile_args, arch, spec.link_args, spec.include_dirs]).encode())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where run-time builds go: ``$TORCHRT_NATIVE_CACHE`` or ``~/.cache/torchrt/native``."""
    env = os.environ.get("TORCHRT_NATIVE_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "torchrt" / "native"


def build_info(library: Path) -> Path:
    """The sidecar of a library: ``x.so`` -> ``x.json`` (its hash, flags and required extensions)."""
    return library.with_suffix(".json")


def write_build_info(library: Path, want_hash: str, arch: Sequence[str]) -> None:
    """Record what ``library`` was built from and which extensions it needs (written before it is used)."""
    info = {"source_hash": want_hash, "arch": list(arch), "requires": sorted(required_features(arch))}
    tmp = build_info(library).with_suffix(".json.tmp")
    tmp.write_text(json.dumps(info, indent=1) + "\n")
    tmp.replace(build_info(library))


def _compiler() -> str | None:
    return os.environ.get("CXX") or shutil.which("c++") or shutil.which("g++") or shutil.which("clang++")


def compile_command(spec: LibrarySpec, out: Path, want_hash: str, arch: Sequence[str]) -> list[str]:
    """The compiler command line that builds ``spec`` into ``out`` with instruction-set flags ``arch``."""
    cxx = _compiler() or "c++"
    inc = [f"-I{spec.root / d}" for d in spec.include_dirs]
    src = [str(spec.root / s) for s in spec.sources]
    return [cxx, *spec.compile_args, *arch, *inc, "-fPIC", "-shared", f'-D{spec.hash_macro}="{want_hash}"',
            *src, "-o", str(out), *spec.link_args]  # fmt: skip


def compile_library(spec: LibrarySpec, out: Path) -> str | None:
    """Compile ``spec`` to ``out`` (atomically, with its sidecar); an error text, or None on success.

    The instruction-set variants of :func:`arch_variants` are tried in turn; the hash written into
    the library and its sidecar is that of the variant that compiled.
    """
    if _compiler() is None:
        return "no C++ compiler found (set CXX, or install g++)"
    out.parent.mkdir(parents=True, exist_ok=True)
    errors = []
    for arch in arch_variants(spec):
        want = source_hash(spec, arch)
        with tempfile.NamedTemporaryFile(dir=out.parent, suffix=".so", delete=False) as tmp:
            tmp_path = Path(tmp.name)
        proc = subprocess.run(compile_command(spec, tmp_path, want, arch), capture_output=True, text=True, check=False)
        if proc.returncode == 0:
            write_build_info(out, want, arch)
            tmp_path.replace(out)  # atomic: concurrent processes never see a half-written library
            return None
        tmp_path.unlink(missing_ok=True)
        errors.append(proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else f"exit {proc.returncode}")
    return f"{_compiler()} failed: {'; '.join(errors)}"


def runs_here(library: Path) -> str | None:
    """Why ``library`` must not be opened on this CPU (its sidecar missing, or extensions the CPU lacks), or None."""
    try:
        info = json.loads(build_info(library).read_text())
    except (OSError, ValueError):
        return f"{library}: no readable build record ({build_info(library).name}), so its CPU needs are unknown"
    missing = sorted(set(info.get("requires", [])) - host_features())
    if missing:
        return f"{library}: built for a CPU with {', '.join(missing[:6])}{' ...' if len(missing) > 6 else ''}, " \
               "which this one lacks"  # fmt: skip
    return None


def recorded_hash(library: Path) -> str | None:
    """The source hash a library's sidecar records (None without one)."""
    try:
        return str(json.loads(build_info(library).read_text())["source_hash"])
    except (OSError, ValueError, KeyError):
        return None


def cached_path(spec: LibrarySpec, arch: Sequence[str]) -> Path:
    """Where the run-time build of ``spec`` with ``arch`` lives: the hash and the CPU digest in its name."""
    return cache_dir() / f"{spec.name}-{source_hash(spec, arch)}-{_cpu_tag(required_features(arch))}.so"


def find_library(
    spec: LibrarySpec, packaged: Sequence[Path], allow_build: bool = True
) -> tuple[Path | None, list[str]]:
    """A library of ``spec`` that matches its sources and runs on this CPU: packaged, cached, or built now.

    Args:
        spec: the library.
        packaged: where an installed build may lie (``setup.py``'s outputs).
        allow_build: whether to compile into :func:`cache_dir` when nothing fits.

    Returns:
        ``(path or None, reasons)``: the reasons each candidate was refused (the caller's warning).
    """
    reasons: list[str] = []
    wanted = {source_hash(spec, arch) for arch in arch_variants(spec)}
    for path in packaged:
        if not path.exists():
            continue
        why = runs_here(path)
        if why is None and recorded_hash(path) not in wanted:
            why = f"{path}: built from another source or with other flags"
        if why is None:
            return path, reasons
        reasons.append(why)
    for arch in arch_variants(spec):
        path = cached_path(spec, arch)
        if path.exists() and runs_here(path) is None and recorded_hash(path) == source_hash(spec, arch):
            return path, reasons
    if not allow_build:
        reasons.append("TORCHRT_NATIVE_BUILD=0 forbids building it now")
        return None, reasons
    first = arch_variants(spec)[0]
    target = cached_path(spec, first)
    err = compile_library(spec, target)
    if err is not None:
        reasons.append(err)
        return None, reasons
    # compile_library may have fallen back to a more portable variant: name that build correctly.
    got = recorded_hash(target)
    for arch in arch_variants(spec):
        if source_hash(spec, arch) == got and cached_path(spec, arch) != target:
            final = cached_path(spec, arch)
            build_info(target).replace(build_info(final))
            target.replace(final)
            return final, reasons
    return target, reasons
