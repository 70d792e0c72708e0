# selfevo-lite: two commands on a fresh machine.
#   make book   bootstrap .venv, execute every chapter (full mode), build the HTML book (student edition:
#               exercises and hints, no solutions)
#   make book-instructor   the instructor edition: every solution, the answers to the open questions
#               and the instructor guide (course plan, exercise table, grading commands)
#   make test   bootstrap .venv, run every test incl. every notebook headless in quick mode + browser check,
#               on TEST_JOBS pytest workers (default 2)
#   make test-fast   the edit-test loop: every test not marked slow (no notebooks, browser, book builds,
#               JupyterLab, Ray sweeps, training runs, grading notebooks); make test stays the full suite
#   make lab    open the chapters in JupyterLab (LAB_ARGS="--no-browser --port 8890" passes options on)
#   make clean  remove build outputs (keeps .venv)
SHELL := /bin/bash
.SHELLFLAGS := -o pipefail -c
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.selfevo-installed
PIPQ := 2>&1 | { grep -v "is ignored: it is neither a file nor a directory" || true; }
# PYTHONDONTWRITEBYTECODE= : a shell that sets it (some containers do) would have every process compile torch,
# scipy and the rest again on each import; the first run writes their bytecode into .venv, later runs read it
HEADLESS := MPLBACKEND=Agg SDL_VIDEODRIVER=offscreen PYTHONHASHSEED=0 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 PYTHONDONTWRITEBYTECODE=
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
# Jupyter refuses to start as root (in a container, say) unless told that this is intended
ALLOW_ROOT := $(shell [ "$$(id -u)" = 0 ] && echo --allow-root)
LAB_ARGS ?=
# make test's pytest workers (pytest-xdist): one per core of the 2-core reference machine
TEST_JOBS ?= 2

.PHONY: all book book-instructor test test-fast lab clean bootstrap chromium

all: test

# --no-compile: Python compiles a module when it is first imported; compiling every file of every wheel up
# front (torch, ray, scipy, ...) is most of the install's time
$(STAMP): requirements.lock pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --no-compile --no-deps -r requirements.lock $(PIPQ)
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e . $(PIPQ)
	$(BIN)/python -m pip check
	@touch $(STAMP)

bootstrap: $(STAMP)

chromium:
	@command -v chromium >/dev/null && command -v chromedriver >/dev/null || \
	  ( $(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq chromium chromium-driver >/dev/null )

book: bootstrap
	$(HEADLESS) MPLBACKEND=module://matplotlib_inline.backend_inline $(BIN)/python -m sphinx -W --keep-going -q -b html book book/_build/html
	@echo "book: $(CURDIR)/book/_build/html/index.html"

book-instructor: bootstrap
	$(HEADLESS) MPLBACKEND=module://matplotlib_inline.backend_inline SELFEVO_EDITION=instructor $(BIN)/python -m sphinx -W --keep-going -q -b html book book/_build/instructor/html
	@echo "instructor book: $(CURDIR)/book/_build/instructor/html/index.html"

test: bootstrap chromium
	$(HEADLESS) SELFEVO_QUICK=1 $(BIN)/python -m pytest -q -rxs --timeout=900 -n $(TEST_JOBS) --dist loadgroup tests

test-fast: bootstrap
	$(HEADLESS) SELFEVO_QUICK=1 $(BIN)/python -m pytest -q -rxs --timeout=900 -n $(TEST_JOBS) --dist loadgroup -m "not slow" tests

lab: bootstrap
	$(BIN)/jupyter lab $(ALLOW_ROOT) $(LAB_ARGS) chapters/

clean:
	rm -rf book/_build book/_static/mathjax build .pytest_cache .jupyter_cache
