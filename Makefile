# Two commands do all the set-up on a fresh machine with Python 3.11 and pip:
#   make serve   bootstrap .venv, install, start the service (SQLite, ./data, simulator)
#   make test    bootstrap .venv, install, lint (ruff, mypy), run the whole suite
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: serve test lint venv bench openapi clean

$(PY):
	$(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

serve: $(STAMP)
	$(VENV)/bin/mrlab serve

# ruff and mypy read their settings from pyproject.toml
lint: $(STAMP)
	$(VENV)/bin/ruff check
	$(VENV)/bin/mypy

test: lint
	$(PY) -m pytest

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(PY) $$b || exit 1; done

openapi: $(STAMP)
	$(VENV)/bin/mrlab openapi --out api/openapi.json

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info
