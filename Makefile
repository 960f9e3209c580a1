# A fresh machine needs only Python 3.11+, pip and make.
#   make reproduce   set up, then reproduce the paper's figures and report (results/paper)
#   make test        set up, then run the tests, the linter and the type checker
#   make check       the quick loop while editing: ruff, and the tests not marked slow
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: setup reproduce test check coverage lint typecheck quick bench docs clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@echo "make: setting up $(VENV): crnsim and its dependencies (a minute or two, once)"
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --progress-bar on -e '.[dev,distributed,rl]'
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

# Coverage of the model's modules, compiled kernels included: numba's JIT off, so every
# @njit function runs as the Python it is written in (slow: a subset of the tests).
COVERAGE_TESTS ?= tests/test_kalman.py tests/test_targets.py \
	tests/test_gospa.py::test_gospa_is_the_definition tests/test_gospa.py::test_parts_by_hand \
	tests/policies/test_distributed.py::test_the_dither_decides_at_the_level \
	tests/policies/test_distributed.py::test_cap_keeps_the_pushers_of_the_smallest_uniforms_and_fills_the_shortfall
coverage: $(STAMP)
	NUMBA_DISABLE_JIT=1 $(BIN)/python -m coverage run -m pytest -q -p no:cacheprovider \
		-m "not slow" $(COVERAGE_TESTS)
	$(BIN)/python -m coverage report

# The quick tests on CHECK_WORKERS processes (pytest-xdist): about 70 s on 2 idle cores.
CHECK_WORKERS ?= 2
check: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/python -m pytest -q -m "not slow" -n $(CHECK_WORKERS)

docs: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[docs]'
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict -d site

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[bench]'
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf $(VENV) results site .pytest_cache .mypy_cache .ruff_cache .hypothesis
	find src -name '*.nbi' -delete -o -name '*.nbc' -delete
