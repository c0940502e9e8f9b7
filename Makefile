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

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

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
