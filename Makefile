# quadteleop: two commands for a fresh machine.
#   make run   installs everything and starts the dashboard server on the embedded simulator
#   make test  installs everything and runs the test suite (unit, integration and browser e2e)
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
WEB_STAMP := web/node_modules/.package-lock.json
ARGS ?=

.PHONY: install run test test-all bench lint clean demo

install: $(STAMP) $(WEB_STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

# the page's libraries (nipplejs, uPlot), from the lockfile; served by the app, never a CDN
$(WEB_STAMP): web/package.json web/package-lock.json
	cd web && npm ci --no-audit --no-fund --loglevel=error
	touch $(WEB_STAMP)

run: install
	$(VENV)/bin/quadteleop serve $(ARGS)

demo: install
	$(VENV)/bin/quadteleop demo --loops 1

# unit tests, plus every end-to-end test of the product (real server, real Chromium, real UDP
# peers), the slow e2e flows included; the slow library checks and the benchmarks stay out
test: install
	$(PY) -m pytest -m "not benchmark and (e2e or not slow)"

test-all: install
	$(PY) -m pytest -m "slow or not slow"

lint: install
	$(VENV)/bin/ruff check server tests

clean:
	rm -rf $(VENV) build *.egg-info web/node_modules
