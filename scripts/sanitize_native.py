"""Run tests against AddressSanitizer and UBSan builds of the native libraries (by hand; not in the suite).

    .venv/bin/python scripts/sanitize_native.py                   # the fuzz of every native entry point
    TORCHRT_FUZZ=300 .venv/bin/python scripts/sanitize_native.py  # more random examples
    .venv/bin/python scripts/sanitize_native.py tests/geometry/test_native.py -k "not fork"

Both libraries (torchrt's kernels and the denoisers' filters) are built with
``-fsanitize=address,undefined,float-cast-overflow`` into a private cache (``TORCHRT_NATIVE_CACHE``,
so no other build is replaced or shadowed: the flags are part of each build's hash), ``libasan`` and
``libstdc++`` are preloaded (ASan must intercept ``__cxa_throw`` before libstdc++ is loaded, or the
first C++ exception in torch aborts it), and pytest runs with this file as a plugin that swaps the
sanitizer flags into the build recipe. Reports go to stderr (pytest runs with ``-s`` so that a report
survives the process): ``runtime error: ...`` for undefined behaviour (execution goes on), and an
``ERROR: AddressSanitizer`` report for a memory error (the process stops there). The first run
compiles both libraries (about a minute); the sanitized kernels run 3-10x slower.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import tempfile
from pathlib import Path

#: Compiler and linker flags of the sanitizer builds (-O1 keeps the reports' stacks readable).
FLAGS = ("-fsanitize=address,undefined,float-cast-overflow", "-fno-omit-frame-pointer", "-g", "-O1")
DEFAULT_ARGS = ["tests/native/test_fuzz_entry_points.py", "-k", "not many"]


def pytest_configure(config: object) -> None:
    """Plugin side (in the pytest process): every library spec gets the sanitizer flags."""
    from torchrt.native import build

    original = build.load_spec

    def load_spec(path: str | Path) -> build.LibrarySpec:
        spec = original(path)
        args = tuple(a for a in spec.compile_args if not a.startswith("-O")) + FLAGS
        return dataclasses.replace(spec, compile_args=args, link_args=(*spec.link_args, FLAGS[0]))

    build.load_spec = load_spec  # type: ignore[assignment]


def _runtime(cxx: str, name: str) -> str:
    path = subprocess.run([cxx, f"-print-file-name={name}"], capture_output=True, text=True, check=True).stdout.strip()
    if not os.path.isabs(path):
        raise SystemExit(f"{cxx} does not know where {name} is (install the compiler's sanitizer runtime)")
    return path


def main(argv: list[str]) -> int:
    """Run pytest with ``argv`` (default: the entry-point fuzz) against sanitizer builds; its exit status."""
    root = Path(__file__).resolve().parents[1]
    cxx = os.environ.get("CXX", "c++")
    cache = Path(tempfile.gettempdir()) / f"torchrt-sanitize-{os.getuid()}"
    env = {
        **os.environ,
        "LD_PRELOAD": " ".join(_runtime(cxx, n) for n in ("libasan.so", "libstdc++.so")),
        "TORCHRT_NATIVE_CACHE": str(cache),
        "ASAN_OPTIONS": os.environ.get("ASAN_OPTIONS", "detect_leaks=0"),
        "UBSAN_OPTIONS": os.environ.get("UBSAN_OPTIONS", "print_stacktrace=1"),
        "PYTHONPATH": os.pathsep.join([str(Path(__file__).resolve().parent), os.environ.get("PYTHONPATH", "")]),
    }
    cmd = [sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider", "-p", "sanitize_native",
           *(argv or DEFAULT_ARGS)]  # fmt: skip
    return subprocess.call(cmd, env=env, cwd=root)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
