# Quick start: `make run` (the main job) and `make test`. Both create .venv and install what is missing.
SHELL := /bin/bash
VENV := .venv
STAMP := $(VENV)/.installed
BIN := $(VENV)/bin

.PHONY: setup run test bench bench-trials lint clean

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/bootstrap.sh
	bash scripts/bootstrap.sh

run: setup
	$(BIN)/sgtm demo --out $${SGTM_DEMO_OUT:-runs/demo}

test: setup
	$(BIN)/python -m pytest -n $${PYTEST_WORKERS:-2} -q

bench: setup
	$(BIN)/sgtm bench sim
	$(BIN)/sgtm bench perception --n 36 --seed 0 --views 4

# The paper's protocol (12 trials per tier) for both perception backends: hours on 2 cores (see README).
bench-trials: setup
	$(BIN)/sgtm bench trials --per-tier $${TRIALS_PER_TIER:-12} --perception classical --workers $${WORKERS:-2}
	$(BIN)/sgtm bench trials --per-tier $${TRIALS_PER_TIER:-12} --perception oracle --workers $${WORKERS:-2}

lint: setup
	$(BIN)/ruff check server tests

clean:
	rm -rf $(VENV) runs .pytest_cache
