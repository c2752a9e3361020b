# Quick start: `make run` (the main job) and `make test`. Both create .venv and install what is missing.
SHELL := /bin/bash
VENV := .venv
STAMP := $(VENV)/.installed
BIN := $(VENV)/bin

.PHONY: setup run demo test test-fast fuzz bench bench-api bench-dashboard bench-labels bench-events bench-soak bench-trials lint clean

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/bootstrap.sh
	bash scripts/bootstrap.sh

# The main job: the service on the simulator with SQLite in ./data (prints the URL and, on first start, the
# admin password; SGTM_ADMIN_PASSWORD chooses it).
run: setup
	SGTM_PUBLIC_DOCS=$${SGTM_PUBLIC_DOCS:-1} $(BIN)/sgtm serve --data-dir $${SGTM_DATA_DIR:-data}

demo: setup
	$(BIN)/sgtm demo --out $${SGTM_DEMO_OUT:-runs/demo}

test: setup
	bash scripts/ensure_postgres.sh
	bash scripts/ensure_chromium.sh
	$(BIN)/python -m pytest -n $${PYTEST_WORKERS:-2} --dist worksteal -q --durations=25

# Everyday work: everything but the long physics runs (marked slow); CI runs `make test`.
test-fast: setup
	bash scripts/ensure_postgres.sh
	$(BIN)/python -m pytest -n $${PYTEST_WORKERS:-2} --dist worksteal -q -m "not slow"

# The API fuzzed from its OpenAPI document with many more examples per operation than the suite's run.
fuzz: setup
	SGTM_FUZZ_EXAMPLES=$${FUZZ_EXAMPLES:-200} $(BIN)/python -m pytest -q tests/api/test_fuzz.py

bench: setup bench-api bench-dashboard bench-labels bench-events
	$(BIN)/sgtm bench sim
	$(BIN)/sgtm bench perception --n 36 --seed 0 --views 4
	$(BIN)/sgtm bench pointcloud

bench-events: setup
	bash scripts/ensure_postgres.sh
	$(BIN)/sgtm bench events --database-url $${SGTM_TEST_PG_URL:-postgresql://postgres:postgres@127.0.0.1:5432/test}

bench-api: setup
	command -v wrk >/dev/null || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq wrk; }
	$(BIN)/sgtm bench api

# A 30-minute mix of clients: latency, 5xx, memory growth and descriptors (docs/security.md has the figures).
bench-soak: setup
	$(BIN)/sgtm bench soak --minutes $${SOAK_MINUTES:-30} --out docs/benchmarks/soak.json

bench-dashboard: setup
	bash scripts/ensure_chromium.sh
	$(BIN)/sgtm bench dashboard

bench-labels: setup
	bash scripts/ensure_chromium.sh
	$(BIN)/sgtm bench labels

# The paper's protocol (12 trials per tier) for both perception backends, resumable from its logs (docs/benchmarks.md).
bench-trials: setup
	$(BIN)/sgtm bench trials --per-tier $${TRIALS_PER_TIER:-12} --perception classical --workers $${WORKERS:-2} \
		--log $${LOG_DIR:-docs/benchmarks}/protocol-classical.jsonl --resume
	$(BIN)/sgtm bench trials --per-tier $${TRIALS_PER_TIER:-12} --perception oracle --workers $${WORKERS:-2} \
		--log $${LOG_DIR:-docs/benchmarks}/protocol-oracle.jsonl --resume

# Ruff (rules and format), the layer contracts of docs/architecture.md (import-linter) and the type checker, all
# configured in pyproject.toml.
lint: setup
	$(BIN)/ruff check server tests
	$(BIN)/ruff format --check server tests
	$(BIN)/lint-imports
	$(BIN)/mypy

clean:
	rm -rf $(VENV) runs .pytest_cache
