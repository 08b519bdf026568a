# pairvo: `make demo` runs the main job, `make test` the tests; both set up .venv first.
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# pip's notes about this machine's local package indexes are noise; real errors still show.
PIP_FILTER := { grep -v -e "^WARNING: Location 'file:" -e "BuildBackendWarning" || true; }

.PHONY: setup demo test bench clean

setup: $(STAMP)

# Reinstall only when the project's dependency files change.
$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip 2>&1 | $(PIP_FILTER)
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test]' 2>&1 | $(PIP_FILTER)
	@touch $(STAMP)

demo: setup
	$(BIN)/python -m pipelines.demo

test: setup
	$(BIN)/python -m pytest -q

bench: setup
	$(BIN)/python -m benchmarks.run $(BENCH)

clean:
	rm -rf $(VENV) build *.egg-info
