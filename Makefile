# exo-ilc: `make demo` (the paper's scenario), `make test` (lint, every test, notebooks,
# doctests), `make test-fast` (the quick tests, between edits), `make test-slow` (only the tests
# marked slow), `make docs` (the static site in site/). Each installs what it needs into .venv,
# quietly: pip's output goes to .venv/install.log, shown only when an install fails.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= runs/paper
DEMO_STAMP := $(VENV)/.demo-stamp
STAMP := $(VENV)/.installed-stamp
DOCS_STAMP := $(VENV)/.docs-stamp
LOG := $(VENV)/install.log
PIP := PIP_NO_INPUT=1 $(BIN)/python -m pip --disable-pip-version-check --no-color install -q
QUIET := >$(LOG) 2>&1 || { echo "pip failed; the end of $(LOG):" >&2; tail -n 30 $(LOG) >&2; exit 1; }
# Where make test leaves the notebooks it executed, for make docs to reuse.
export EXO_ILC_EXECUTED_NOTEBOOKS := $(CURDIR)/build/notebooks

.PHONY: demo test docs lint format bench clean test-slow test-fast

$(BIN)/python:
	@echo "creating $(VENV)"
	@$(PYTHON) -m venv $(VENV)

# The demo needs exo-ilc and its dependencies only (no test tools, no MyoSuite).
$(DEMO_STAMP): pyproject.toml | $(BIN)/python
	@echo "installing exo-ilc (log: $(LOG))"
	@$(PIP) -e . $(QUIET)
	@touch $@

$(STAMP): pyproject.toml | $(BIN)/python
	@echo "installing exo-ilc with the test, myo and osim extras (log: $(LOG))"
	@$(PIP) -e '.[test,myo,osim]' $(QUIET)
	@touch $@ $(DEMO_STAMP)

$(DOCS_STAMP): pyproject.toml | $(BIN)/python
	@echo "installing exo-ilc with the docs extra (log: $(LOG))"
	@$(PIP) -e '.[docs]' $(QUIET)
	@touch $@ $(DEMO_STAMP)

demo: $(DEMO_STAMP)
	@echo "running the paper's scenario into $(OUT)"
	@$(BIN)/exo-ilc paper --out $(OUT)

LINTED := src tests benchmarks notebooks tools

lint: $(STAMP)
	@echo "linting"
	@$(BIN)/ruff check $(LINTED)
	@$(BIN)/ruff format --check $(LINTED)

format: $(STAMP)
	$(BIN)/ruff check --fix $(LINTED)
	$(BIN)/ruff format $(LINTED)

test: lint
	@echo "benchmarks, quick"
	@$(BIN)/python benchmarks/run.py --quick
	@echo "the test suite, the slow tests included"
	@$(BIN)/python -m pytest tests
	@echo "the docstring examples"
	@$(BIN)/python -m pytest --doctest-modules src/exo_ilc -q

# Only the tests marked slow (make test runs them too): the README's commands run as printed,
# and every test over about 2 s (whole runs, sessions driven through processes, the engines'
# contract on every robot).
test-slow: $(STAMP)
	@$(BIN)/python -m pytest tests -m slow

# What to run between edits: every test not marked slow, browser, notebook or myo (markers in
# pyproject.toml), no lint, no benchmarks; under 3 minutes on 2 cores.
test-fast: $(STAMP)
	@$(BIN)/python -m pytest tests -q -m "not slow and not browser and not notebook and not myo"

# The notebooks are executed for the site unless make test left executed copies newer than
# them and than src/ (tools/docs_site.py); --strict turns a broken link into an error.
docs: $(DOCS_STAMP)
	@echo "assembling the site's pages (notebooks executed or reused)"
	@$(BIN)/python tools/docs_site.py
	@echo "building the site into site/"
	@NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet
	@$(BIN)/python tools/docs_site.py check

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf $(VENV) runs site build .cache .pytest_cache .ruff_cache
