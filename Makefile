# The two commands of the README's Quick start are `make demo` and `make test`.
# Each creates .venv from pyproject.toml on first use (and again when it changes).
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $@

.PHONY: install demo test lint system-deps
install: $(BIN)/.installed

system-deps:
	bash .ci/system-deps.sh

demo: $(BIN)/.installed
	$(BIN)/handover demo

lint: $(BIN)/.installed
	$(BIN)/ruff check replay pipeline perception sim tests benchmarks
	$(BIN)/mypy replay sim perception pipeline
	$(BIN)/lint-imports

test: lint system-deps
	$(BIN)/python -m pytest -n 2 --durations=15
