# Fresh machine: `make render` (set up, render the default scene) or `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.setup-stamp

.PHONY: setup render test test-slow lint bench clean

# torch==2.13.0 (CPU wheel on local disk) goes in first, so that no dependency pulls a CUDA build.
# The editable install also compiles the native ray kernel (setup.py, about 3 s).
$(STAMP): pyproject.toml setup.py torchrt/geometry/csrc/rays.cpp torchrt/geometry/csrc/flags.py
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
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
	$(BIN)/python benchmarks/bench_paths.py

clean:
	rm -rf $(VENV) out
