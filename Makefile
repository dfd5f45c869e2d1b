# Quick start: `make demo` and `make test`. Both create or refresh the local
# virtual environment .venv, install the project into it, build the FMUs into
# build/ and then run.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
FMU_SOURCES := $(shell find fmu_src \( -name '*.py' -o -name '*.c' -o -name '*.h' \) -not -path '*/__pycache__/*')
FMUS   := build/.fmus-built
OUT    ?= results

# pytest-xdist workers: one per core (2 on the project's 2-core machine)
TEST_WORKERS ?= auto
PYTEST := $(PY) -m pytest -p no:cacheprovider

.PHONY: all venv build demo figures test test-long check clean distclean

all: build

venv: $(STAMP)

# setup.py builds the master's C step loop (cosim/step_loop_build.py) at the install
$(STAMP): pyproject.toml setup.py cosim/step_loop.c cosim/step_loop_build.py
	@# tests/test_relocation.py renames .venv while it runs; if it was killed, rename it back.
	@if [ ! -e $(VENV) ] && [ -d $(VENV).hidden-by-test ]; then mv $(VENV).hidden-by-test $(VENV); fi
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@# the build requirements (pyproject.toml) into .venv first, so that the install
	@# builds with them there instead of unpacking a second Zig into an isolated env
	$(PY) -m pip install --quiet --disable-pip-version-check 'setuptools>=68' 'ziglang>=0.11'
	$(PY) -m pip install --quiet --disable-pip-version-check --no-build-isolation -e '.[test]'
	@touch $(STAMP)

build: $(FMUS)

VARIANTS := $(wildcard cosim/variants/*.toml) cosim/ssp.py

$(FMUS): $(STAMP) $(FMU_SOURCES) $(VARIANTS)
	$(PY) -m fmubuild --out build
	$(PY) -m cosim.ssp --build build
	@touch $(FMUS)

demo: build
	$(PY) -m cosim demo --out $(OUT)
	$(PY) -m cosim analyze --out $(OUT)

# README's figure: the demo's deflection plot, committed (cosim/reports/figures)
figures: demo
	cp $(OUT)/deflection.png cosim/reports/figures/deflection.png

# The quick tier: every test not marked `long` (pyproject.toml), across the cores.
test: build
	$(PYTEST) -n $(TEST_WORKERS) --dist worksteal

# The long tier: the full-size studies, fuzzing and soaks, then the tests that must
# run alone (`exclusive`: they hide the build's .venv from every other process).
test-long: build
	$(PYTEST) -n $(TEST_WORKERS) --dist worksteal -m "long and not exclusive"
	$(PYTEST) -m "long and exclusive"

# Lint, format and types (configured in pyproject.toml).
CHECKED := cosim fmu_src/mastsway
DEV_STAMP := $(VENV)/.dev-installed
$(DEV_STAMP): $(STAMP)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-build-isolation -e '.[test,dev]'
	@touch $(DEV_STAMP)

check: $(DEV_STAMP)
	$(PY) -m ruff check $(CHECKED)
	$(PY) -m ruff format --check $(CHECKED)
	$(PY) -m mypy $(CHECKED)

clean:
	rm -rf build/*.fmu build/*.ssp build/.fmus-built $(OUT)

distclean: clean
	rm -rf $(VENV)
