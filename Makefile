# The two commands of the README's Quick start are `make demo` and `make test`.
# Each creates .venv from pyproject.toml on first use (and again when it changes), with
# every extra: `pip install -e '.[all,dev]'`. `make test` also builds .venv-core, the
# base install alone (`pip install -e .`: the replay tools, no torch/pybullet/coacd/
# filterpy/trimesh/opencv), and runs rescore, diagnose and compare in it on the goldens.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
CORE := .venv-core

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[all,dev,ray]'
	touch $@

# The MediaPipe hand models (Apache-2.0): extracted from the pinned mediapipe wheel,
# sha256-checked, cached in ~/.cache/handover/models (no-op when already there).
models: $(BIN)/.installed
	$(BIN)/python -m perception.hand_models

$(CORE)/bin/.installed: pyproject.toml
	rm -rf $(CORE)
	$(PYTHON) -m venv $(CORE)
	$(CORE)/bin/pip install --quiet --upgrade pip
	$(CORE)/bin/pip install --quiet -e .
	touch $@

.PHONY: install models demo test lint system-deps core-check
install: $(BIN)/.installed models

system-deps:
	bash .ci/system-deps.sh

demo: $(BIN)/.installed models
	$(BIN)/handover demo

lint: $(BIN)/.installed
	$(BIN)/ruff check replay pipeline perception sim tests benchmarks
	$(BIN)/mypy replay sim perception pipeline
	$(BIN)/lint-imports

core-check: $(CORE)/bin/.installed $(BIN)/.installed
	$(CORE)/bin/python tests/replay/core_only.py --reference $(BIN)/handover

test: lint system-deps core-check models
	$(BIN)/python -m pytest -n 2 --durations=15
