# Two commands do all the set-up on a fresh machine with Python 3.11 and pip:
#   make serve   bootstrap .venv, install, start the service (SQLite, ./data, simulator)
#   make test    bootstrap .venv, install, lint (ruff, mypy), run the whole suite
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

NODE_DEPS := tests/node/node_modules/.installed

.PHONY: serve test lint venv bench openapi clean node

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

# the TypeScript MCAP reader (@mcap/core) the tests check every written file with; skipped
# (the tests say why) where node/npm are missing
$(NODE_DEPS): tests/node/package.json tests/node/package-lock.json
	if command -v npm >/dev/null; then (cd tests/node && npm ci --no-audit --no-fund --silent && touch node_modules/.installed) \
	  || echo "node: npm ci failed in tests/node; the TypeScript reader checks will skip"; fi

node: $(NODE_DEPS)

# two workers (pytest-xdist); the timing-sensitive folders share one (tests/conftest.py)
TEST_WORKERS ?= 2
test: lint $(NODE_DEPS)
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadgroup

# one table of every figure (benchmarks/run_all.py); BENCH=--full adds the 1-hour cases
bench: $(STAMP)
	$(PY) benchmarks/run_all.py $(BENCH) --out docs/performance.md

openapi: $(STAMP)
	$(VENV)/bin/mrlab openapi --out api/openapi.json

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info tests/node/node_modules
