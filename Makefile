# fsi-cosim: the two set-up commands of the README, and a few helpers.
#   make demo   run the main job (creates .venv on first use)
#   make test   run the test suite (all tiers; what CI runs)
#   make test-fast   the fast tier: everything not marked slow, on two processes (pytest-xdist)
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: demo test test-fast lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[test,mpi]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/mbs-server run cases/demo_cell_channel.yaml
	$(BIN)/mbs-server plot results/demo_cell_channel.h5

test: $(STAMP)
	$(BIN)/pytest

test-fast: $(STAMP)
	$(BIN)/pytest -m "not slow" -n 2

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: $(STAMP)
	$(BIN)/python benchmarks/protocol_roundtrip.py --out docs/benchmarks.md

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache *.egg-info results
