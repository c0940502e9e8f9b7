# Fresh machine: `make render` (set up, render the default scene) or `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.setup-stamp

.PHONY: setup render test test-slow lint bench clean

# torch==2.13.0 (CPU wheel on local disk) goes in first, so that no dependency pulls a CUDA build.
# Where pip would pull the CUDA build instead: make setup TORCH_INDEX=https://download.pytorch.org/whl/cpu
# The editable install also compiles the native kernels (setup.py, about 4 s).
TORCH_INDEX ?=
NATIVE_SOURCES := $(wildcard torchrt/*/csrc/* torchrt/native/sources.py torchrt/native/build.py denoise/csrc/*)
$(STAMP): pyproject.toml setup.py $(NATIVE_SOURCES)
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0 $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX))
	$(BIN)/pip install --quiet -e '.[test,bench]'
	touch $(STAMP)

setup: $(STAMP)

render: $(STAMP)
	$(BIN)/torchrt render demo -o out/demo.exr --png out/demo.png

# The second run: the golden renders and the native-kernel tests again on torch's AVX2 kernels (on an
# AVX-512 machine the first run takes the AVX-512 ones), so both code paths stay tested.
# Left out on a CPU without AVX2, where torch would be made to run instructions it lacks.
# The third run: the native-kernel tests on libraries built for the x86-64-v2 baseline (no AVX, no FMA)
# into a scratch cache, so the portable build a CPU without -march=native's extensions gets is tested too.
NATIVE_TESTS := tests/test_golden.py tests/geometry/test_native.py tests/lights/test_light_bvh_native.py \
	tests/denoise/test_native_kernels.py tests/integrators/test_native_path.py tests/materials/test_native_bsdfs.py \
	tests/lights/test_native_lights.py tests/sampling/test_native_samplers.py tests/camera/test_native_camera.py \
	tests/native
HAS_AVX2 := import sys, torch; sys.exit(torch.backends.cpu.get_cpu_capability() not in ("AVX2", "AVX512"))
IS_X86 := import platform, sys; sys.exit(platform.machine() not in ("x86_64", "AMD64"))

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q
	@if $(BIN)/python -c '$(HAS_AVX2)'; then \
		echo "ATEN_CPU_CAPABILITY=avx2 $(BIN)/python -m pytest -q $(NATIVE_TESTS)"; \
		ATEN_CPU_CAPABILITY=avx2 $(BIN)/python -m pytest -q $(NATIVE_TESTS); \
	else echo "no AVX2 on this CPU: the AVX2 run of the golden and native-kernel tests is left out"; fi
	@if $(BIN)/python -c '$(IS_X86)'; then \
		cache=$$(mktemp -d); trap 'rm -rf "$$cache"' EXIT; \
		echo "TORCHRT_NATIVE_ARCH=x86-64-v2 $(BIN)/python -m pytest -q $(NATIVE_TESTS)"; \
		TORCHRT_NATIVE_ARCH=x86-64-v2 TORCHRT_NATIVE_CACHE=$$cache $(BIN)/python -m pytest -q $(NATIVE_TESTS); \
	else echo "not x86-64: the baseline-ISA run of the native-kernel tests is left out"; fi

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_rays.py --out benchmarks/RESULTS.md
	$(BIN)/python benchmarks/bench_samplers.py --out benchmarks/RESULTS.md
	$(BIN)/python benchmarks/bench_light_bvh.py
	$(BIN)/python benchmarks/bench_nee_splitting.py --resolution 96 72 --seeds 8
	$(BIN)/python benchmarks/bench_lesson_ratios.py
	$(BIN)/python benchmarks/bench_paths.py

# Executed copies of the notebooks, outputs included, in docs/notebooks/ (quick mode; needs the docs extra).
.PHONY: notebooks-html
notebooks-html: $(STAMP)
	$(BIN)/python -c "import nbconvert" 2>/dev/null || $(BIN)/pip install --quiet -e '.[docs]'
	$(BIN)/python scripts/make_notebooks_html.py

clean:
	rm -rf $(VENV) out
