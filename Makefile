# pairvo: `make demo` runs the main job, `make test` the tests; both set up .venv first.
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# pip's notes about this machine's local package indexes are noise; real errors still show.
PIP_FILTER := { grep -v -e "^WARNING: Location 'file:" -e "BuildBackendWarning" || true; }

.PHONY: setup browser demo models test test-fast bench lint clean

setup: $(STAMP)

# A .venv copied or moved from another checkout still runs that checkout's code (the scripts'
# absolute shebangs, the editable install's source paths): such a .venv is rebuilt here. Checked
# without starting Python, so an unchanged checkout's `make setup` stays a no-op.
VENV_ELSEWHERE := $(shell test -e $(BIN)/python || exit 0; \
	sb=$$(head -n1 $(BIN)/pip 2>/dev/null | cut -c3-); \
	case "$$sb" in (*/bin/python*) [ "$$(dirname "$$sb")" = "$(CURDIR)/$(BIN)" ] || { echo yes; exit 0; };; esac; \
	for f in $(VENV)/lib/python*/site-packages/__editable___pairvo_*finder.py; do \
	  [ -f "$$f" ] && ! grep -qF "'$(CURDIR)/pipelines'" "$$f" && { echo yes; exit 0; }; \
	done; true)
ifeq ($(VENV_ELSEWHERE),yes)
$(STAMP): FORCE
endif
.PHONY: FORCE
FORCE:

# Reinstall only when the project's dependency files change (or the .venv belongs elsewhere).
$(STAMP): pyproject.toml constraints.txt
	@if [ "$(VENV_ELSEWHERE)" = yes ]; then echo "$(VENV) was built for another checkout: rebuilding it for $(CURDIR)"; \
	  rm -rf $(VENV); fi
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip 2>&1 | $(PIP_FILTER)
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test,lint]' 2>&1 | $(PIP_FILTER)
	@touch $(STAMP)

demo: setup
	$(BIN)/python -m pairvo.pipelines.demo

# the shipped models (models/pretrained/): render, extract, train and score configs/corpus.yaml's corpus, then
# ship; resumable (finished stages are reused), about an hour on 2 cores
models: setup
	$(BIN)/python -m pairvo.pipelines.build_models

# The report test opens report.html in headless Chromium (Debian's package).
browser:
	@command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 || { \
	  echo "installing Debian's chromium (for the report test)"; \
	  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; } \
	  || echo "warning: could not install chromium; the report's browser test will skip (fail under CI)"; }

test: setup browser
	$(BIN)/python -m pytest -q

# the edit-test loop: every test but the slow tier (those that render, train, build a wheel, run
# the notebook or start a browser: tests/conftest.py); `make test` (CI) still runs them all
test-fast: setup
	$(BIN)/python -m pytest -q -m "not slow"

bench: setup
	$(BIN)/python -m benchmarks.run $(BENCH)

# ruff (lint and format check) and mypy, configured in pyproject.toml; clean on the tree
# mypy cannot follow the editable install's finder, so it checks the package `pairvo` through a tree of
# links (build/typecheck/pairvo/<folder> -> <folder>) that spells the installed names
TYPECHECK := build/typecheck
lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	@mkdir -p $(TYPECHECK)/pairvo && for p in core configs features models pipelines; do \
	  ln -sfn ../../../$$p $(TYPECHECK)/pairvo/$$p; done
	cd $(TYPECHECK) && MYPYPATH=. $(CURDIR)/$(BIN)/mypy --config-file $(CURDIR)/pyproject.toml -p pairvo

clean:
	rm -rf $(VENV) build *.egg-info
