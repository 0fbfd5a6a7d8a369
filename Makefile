# Two commands set everything up on a machine with Python 3 and make:
#   make run    installs into .venv, then runs the main job
#   make test   installs into .venv, then runs the test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test test-all lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/drake-cito task --beta 7
	$(BIN)/drake-cito zero-torque --beta 7

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m ""

lint: $(STAMP)
	$(BIN)/ruff check drake_cito scripts tests

bench: $(STAMP)
	$(BIN)/python scripts/bench_rollout.py

clean:
	rm -rf $(VENV) build *.egg-info
