# One-command set-up: every target creates .venv and installs the pinned project first.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: install serve test lint bench openapi train evaluate clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[hydra,dev]'
	touch $(STAMP)

install: $(STAMP)

serve: $(STAMP)
	$(VENV)/bin/ceci serve

test: $(STAMP)
	$(PY) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

bench: $(STAMP)
	$(PY) -m bench.run_all

openapi: $(STAMP)
	$(PY) -m service.api.openapi_export openapi/openapi.json

train: $(STAMP)
	$(VENV)/bin/ceci train

evaluate: $(STAMP)
	$(VENV)/bin/ceci evaluate

clean:
	rm -rf $(VENV) .mypy_cache .ruff_cache .pytest_cache
