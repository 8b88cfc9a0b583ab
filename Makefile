# quadteleop: two commands for a fresh machine.
#   make run   installs everything and starts the product on the embedded simulator
#   make test  installs everything and runs the test suite
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install run test test-all bench lint clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

run: install
	$(VENV)/bin/quadteleop demo --loops 1

test: install
	$(PY) -m pytest

test-all: install
	$(PY) -m pytest -m "slow or not slow"

lint: install
	$(VENV)/bin/ruff check server tests

clean:
	rm -rf $(VENV) build *.egg-info
