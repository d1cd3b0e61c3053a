# Two set-up commands for a fresh machine with Python 3.11 and pip: `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed-stamp

.PHONY: demo test check build lint bench fuzz clean

# pytest-xdist: one worker per core; tests/conftest.py keeps the tests that share a module fixture on one worker
# (--dist loadgroup) and hands out the longest first (--no-loadscope-reorder keeps that order).
XDIST = -n auto --dist loadgroup --no-loadscope-reorder
# Every command here keeps the bytecode of what it imports (the project's modules, its libraries, pytest's
# rewritten test modules), as Python does by default, also where the caller's environment sets
# PYTHONDONTWRITEBYTECODE: the suite starts some 300 interpreters, each of which would compile the orchestrator
# again (0.08 s of CPU each), and the install leaves the compiling to the first import (below).
WRITE_BYTECODE = PYTHONDONTWRITEBYTECODE=

# The install: uv (from PyPI, by pip) installs the same versions as pip from the same index in well under half
# pip's time (docs/benchmarks.md, "Test suite"); pip itself where uv cannot be had. uv does not compile every
# module of every library up front (27 s of CPU, 13 s on two cores, mostly modules nothing here imports): each is
# compiled at its first import, and `make build` and `make demo` import what a run uses.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	if $(BIN)/python -m pip install --quiet 'uv>=0.5' 2>/dev/null; then \
		$(BIN)/uv pip install --quiet --python $(BIN)/python -e '.[dev]'; \
	else \
		$(BIN)/python -m pip install --quiet --upgrade pip && $(BIN)/python -m pip install --quiet -e '.[dev]'; \
	fi
	touch $(STAMP)

build: $(STAMP)
	$(WRITE_BYTECODE) $(BIN)/spacecosim build

demo: build
	$(WRITE_BYTECODE) $(BIN)/spacecosim demo

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports

# Every test, slow ones included (CI runs this: .ci/run); PYTEST_ARGS adds pytest options (-k, -x, ...).
# NO_TESTS=ok makes pytest's exit status 5 (no test collected) a success, as CI wants it.
test: build lint
	$(WRITE_BYTECODE) $(BIN)/python -m pytest $(XDIST) --durations=25 $(PYTEST_ARGS); status=$$?; \
	if [ $$status -eq 5 ] && [ "$(NO_TESTS)" = ok ]; then echo "make test: no test was collected (pytest exit 5)"; \
		status=0; fi; exit $$status

# The edit-test loop: the physics and orchestrator tests not marked slow (under a minute on two cores).
check: build
	$(BIN)/ruff check .
	$(WRITE_BYTECODE) $(BIN)/python -m pytest $(XDIST) -q -m "not slow" tests/physics tests/orchestrator tests/test_docs_stand_alone.py

bench: build
	for b in bench/bench_*.py; do $(WRITE_BYTECODE) $(BIN)/python $$b; done

clean:
	rm -rf build $(VENV)

# The bad-input fuzzing at scale (issue 13): 10^5 mutated scenarios and 10^4 damaged logs, and issue 21's edges
# (run_fuzz.py's defaults: 2 000 damaged FMUs and SSP packages each, 5 000 damaged checkpoint logs, 5 000 sets
# of output paths, 500 runs into a tiny full file system where a tmpfs can be mounted), with a table of what
# was tried and what happened (tests/fuzz/run_fuzz.py; the CI suite runs the same strategies, fewer cases).
fuzz: $(STAMP)
	$(BIN)/python tests/fuzz/run_fuzz.py --scenarios 100000 --logs 10000
