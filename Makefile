# Each target bootstraps .venv itself, so a fresh clone needs only `make repro` or `make test`.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
export DVC_NO_ANALYTICS := 1

.PHONY: setup tools test lint repro bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

# Outside Python, two tests use: Debian's Chromium (the viewer's browser test) and the MCAP
# TypeScript reader (tests/foxglove_reader, npm). Installed here where possible, else those
# tests are skipped; CI sets REQUIRE_TOOLS=1, where they fail instead.
tools: tests/foxglove_reader/node_modules/.installed
	@command -v chromium >/dev/null || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	  { apt-get install -y -qq chromium >/dev/null 2>&1 || \
	    { apt-get update -qq && apt-get install -y -qq chromium >/dev/null; }; }; } || \
	  echo "no chromium and no apt-get as root: the viewer's browser test will be skipped"

tests/foxglove_reader/node_modules/.installed: tests/foxglove_reader/package-lock.json
	@if command -v npm >/dev/null; then cd tests/foxglove_reader && npm ci --silent && \
	  touch node_modules/.installed; else echo "no npm: the TypeScript reader test is skipped"; fi

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: $(STAMP) lint tools
	$(BIN)/pytest -q -n auto --durations=15

# PROFILE=profiles/thesis.yaml runs a params profile: an overlay merged over params.yaml into
# the run folder runs/<name> (a worktree of HEAD sharing the DVC cache); params.yaml stays.
RUN_DIR = $(if $(PROFILE),runs/$(basename $(notdir $(PROFILE))),.)
repro: $(STAMP)
	$(BIN)/python -m stages.graph --check
	$(if $(PROFILE),$(BIN)/python -m stages.profile $(PROFILE) --run-dir $(RUN_DIR))
	cd $(RUN_DIR) && PATH=$(abspath $(BIN)):$$PATH $(abspath $(BIN))/dvc repro
	cd $(RUN_DIR) && $(abspath $(BIN))/python -m stages.times

bench: $(STAMP)
	$(BIN)/python benchmarks/collect_throughput.py
	$(BIN)/python benchmarks/controller_latency.py
	$(BIN)/python benchmarks/train_throughput.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
