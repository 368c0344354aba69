# nsmc: every target creates .venv and installs what it needs if missing.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export NUMBA_CACHE_DIR ?= $(CURDIR)/.numba_cache

.PHONY: demo test test-all fuzz bench bench-compare lint docs docs-check clean

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[all,bench,lint]"
	@touch $(STAMP)

demo: $(STAMP)  ## reproduce the paper on the built-in default (results/paper/)
	$(BIN)/nsmc reproduce --out results/paper

# two worker processes (pytest-xdist; the longest tests are collected first, tests/conftest.py).
# --dist load: measured 5 min 28 s from an empty numba cache against 7 min 55 s with worksteal
XDIST := -n 2 --dist load

test: $(STAMP)  ## the whole default test suite
	$(BIN)/python -m pytest -q $(XDIST)

test-all: $(STAMP)  ## including slow studies
	$(BIN)/python -m pytest -q $(XDIST) --runslow

# the property-based fuzzing of every option (tests/test_fuzz_options.py) with
# FUZZ_EXAMPLES examples per property instead of the default suite's small sample; the
# tally (inputs, refusals, tracebacks, invalid values accepted) in results/fuzz.json
FUZZ_EXAMPLES ?= 800
fuzz: $(STAMP)  ## long fuzzing run of the option tables (> 10 000 inputs)
	@mkdir -p results
	NSMC_FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) NSMC_FUZZ_REPORT=$(CURDIR)/results/fuzz.json \
		$(BIN)/python -m pytest -q -p no:xdist tests/test_fuzz_options.py
	@cat results/fuzz.json | head -20

bench: $(STAMP)  ## speed benchmarks (ratios against references measured in the same run)
	$(BIN)/python benchmarks/bench.py --json results/bench.json
	$(BIN)/python benchmarks/step_times.py --json results/step_times.json
	$(BIN)/python benchmarks/c_step.py --json results/c_step.json
	$(BIN)/python benchmarks/c_loop.py --json results/c_loop.json

bench-compare: $(STAMP)  ## this checkout against another: make bench-compare BASE=<other>/src
	@test -n "$(BASE)" || { echo "usage: make bench-compare BASE=<src folder of another checkout>" >&2; exit 2; }
	$(BIN)/python benchmarks/bench.py --compare-with "$(BASE)" --json results/bench_compare.json

docs: $(STAMP)  ## the documentation site, strict (a warning fails it), into site/
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

# the strict build, a broken link failing it, pages in headless Chromium (screenshots
# into results/docs_screenshots/), and every tutorial run as written (a few minutes)
docs-check: $(STAMP)
	NSMC_SCREENSHOT_DIR=$(CURDIR)/results/docs_screenshots $(BIN)/python -m pytest -q \
		-p no:xdist --runslow tests/test_docs_site.py tests/test_tutorials.py

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks mkdocs_hooks.py
	$(BIN)/mypy

clean:
	rm -rf $(VENV) .numba_cache .pytest_cache results site
