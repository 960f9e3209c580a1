# A fresh machine needs only Python 3.11+, pip and make.
#   make reproduce   set up, then reproduce the paper's figures and report (results/paper)
#   make test        set up, then run the tests, the linter and the type checker
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: setup reproduce test lint typecheck quick bench docs clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,distributed,rl]'
	touch $(STAMP)

reproduce: $(STAMP)
	$(BIN)/crnsim reproduce $(ARGS)

quick: $(STAMP)
	$(BIN)/crnsim reproduce --quick --out results/quick --force

test: $(STAMP)
	$(BIN)/python -m pytest
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy src/crnsim

docs: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[docs]'
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict -d site

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[bench]'
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf $(VENV) results site .pytest_cache .mypy_cache .ruff_cache .hypothesis
	find src -name '*.nbi' -delete -o -name '*.nbc' -delete
