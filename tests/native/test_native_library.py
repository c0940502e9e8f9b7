"""torchrt.native: one library, checked calls, CPU-aware names and build records, one load per process."""

from __future__ import annotations

import ctypes
import json
import os
import subprocess
import sys
import textwrap

import pytest

from torchrt import native
from torchrt.native import build

pytestmark = pytest.mark.skipif(not native.available(), reason="no C++ compiler: the tensor path is all there is")


@pytest.mark.parametrize(
    ("code", "message"),
    [(1, "invalid argument on purpose"), (2, "bad_alloc"), (3, "chunk 5 failed on a pool thread")],
)
def test_a_failed_call_is_a_python_exception(code, message):
    """A C++ exception (thrown on the caller's thread or on a pool thread) becomes NativeError, not a crash."""
    fn = native.function("trt_fail_for_test", [ctypes.c_int])
    with pytest.raises(native.NativeError, match=message):
        native.call(fn, code)
    native.call(fn, 0)  # the library keeps working after a failure


def test_a_library_built_for_other_cpu_extensions_is_refused_unopened(tmp_path):
    """The build record's extensions are checked against this CPU before the file is opened."""
    fake = tmp_path / "kernels-x.so"
    fake.write_bytes(b"not a library: opening it would fail loudly")
    build.write_build_info(fake, build.source_hash(native.spec()), ["-march=native"])
    info = json.loads(build.build_info(fake).read_text())
    info["requires"].append("avx1024_imaginary")
    build.build_info(fake).write_text(json.dumps(info))
    why = build.runs_here(fake)
    assert why is not None and "avx1024_imaginary" in why
    found, reasons = build.find_library(native.spec(), [fake], allow_build=False)
    assert found != fake and any("avx1024_imaginary" in r for r in reasons)


def test_a_library_without_build_record_is_refused(tmp_path):
    lib = tmp_path / "kernels-y.so"
    lib.write_bytes(b"")
    assert "no readable build record" in str(build.runs_here(lib))


def test_cache_names_carry_the_hash_and_the_cpu(monkeypatch, tmp_path):
    """Builds for different instruction sets have different hashes and cache names."""
    monkeypatch.setenv("TORCHRT_NATIVE_CACHE", str(tmp_path))
    spec = native.spec()
    native_arch, baseline = ("-march=native",), ("-march=x86-64-v2",)
    assert build.source_hash(spec, native_arch) != build.source_hash(spec, baseline)
    a, b = build.cached_path(spec, native_arch), build.cached_path(spec, baseline)
    assert a != b and a.parent == tmp_path
    assert build.required_features(baseline) <= build.required_features(("-march=x86-64-v3",))
    assert build.required_features(()) == frozenset()
    monkeypatch.setenv("TORCHRT_NATIVE_ARCH", "x86-64-v2")
    assert build.arch_variants(spec) == [baseline, ()]


def test_first_load_from_two_threads_builds_once_and_both_get_it(tmp_path):
    """The first load holds a lock: a second thread waits for the build instead of taking the tensor path."""
    code = textwrap.dedent(
        """
        import threading
        from torchrt import native
        native._packaged = lambda: []
        got = []
        threads = [threading.Thread(target=lambda: got.append(native.library() is not None)) for _ in range(2)]
        for t in threads: t.start()
        for t in threads: t.join()
        print(got, len(list(native.build.cache_dir().glob("kernels-*.so"))))
        """
    )
    env = {**os.environ, "TORCHRT_NATIVE_CACHE": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    assert out.split() == ["[True,", "True]", "1"]


def test_the_loaded_library_is_built_for_the_asked_instruction_set():
    """Under TORCHRT_NATIVE_ARCH (the baseline run of `make test`) the tests really exercise that build."""
    arch = os.environ.get("TORCHRT_NATIVE_ARCH", "native").strip()
    path = native.library_path()
    assert path is not None
    info = json.loads(build.build_info(path).read_text())
    if arch != "native":
        assert info["arch"] in ([f"-march={arch}"], []), info
    else:
        assert info["arch"] in (list(a) for a in build.arch_variants(native.spec())), info
