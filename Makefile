# `make run` and `make test` each build .venv first if it is missing or stale.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.socialrow-installed

.PHONY: run test lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==2.13.0   # CPU build first: a bare torch pulls CUDA
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/socialrow evaluate --agent idm --agent aggressive --agent sf-hldm --agent ddqn --each \
		--density low,medium,high --episodes 3 --duration 20 --seed 0 --workers 2 --out results/run

test: $(STAMP)
	$(BIN)/python -m pytest -n 2 -q

lint: $(STAMP)
	$(BIN)/ruff check . && $(BIN)/ruff format --check . && $(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python bench/env_speed.py --quick

clean:
	rm -rf $(VENV) results .pytest_cache .mypy_cache .ruff_cache
