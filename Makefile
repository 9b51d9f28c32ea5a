# One-command set-up: every target creates .venv and installs the pinned project first.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
# torch comes from PyTorch's CPU index, as in the Dockerfile (PyPI's wheel pulls in CUDA). On a
# CUDA machine: make TORCH_INDEX=https://download.pytorch.org/whl/cu126 install
TORCH_INDEX ?= https://download.pytorch.org/whl/cpu
TORCH_VERSION := $(shell sed -n 's/^torch==//p' constraints.txt)

.PHONY: install serve test lint bench openapi train evaluate model-card docs clean

# torch alone first (--no-deps: its dependencies come from PyPI, pinned, in the second step).
# The pip configuration's --find-links is searched too, so a wheel on disk also does.
$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet --no-deps --index-url $(TORCH_INDEX) torch==$(TORCH_VERSION)
	$(PY) -m pip install --quiet -c constraints.txt -e '.[hydra,dev]'
	touch $(STAMP)

install: $(STAMP)

serve: $(STAMP)
	$(VENV)/bin/ceci serve

# The whole suite in one worker process per core (pytest-xdist); work stealing evens out the
# long tests. A plain `pytest` runs in one process.
test: $(STAMP)
	$(PY) -m pytest -q -n auto --dist worksteal

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy
	$(VENV)/bin/lint-imports

bench: $(STAMP)
	$(PY) -m bench.run_all

openapi: $(STAMP)
	$(PY) -m service.api.openapi_export openapi/openapi.json

# Writes runs/ceci.pt and its card runs/ceci.json (the shipped model stays as it is).
train: $(STAMP)
	$(VENV)/bin/ceci train

# Regenerates the committed report of the shipped model, then its model card.
evaluate: $(STAMP)
	$(VENV)/bin/ceci evaluate --model-path model/weights/ceci_3.0.pt --out reports
	$(MAKE) model-card

# The shipped model's card, generated from the checkpoint and its report (never edited by hand).
model-card: $(STAMP)
	$(VENV)/bin/ceci model-card model/weights/ceci_3.0.pt --report reports/report.json

# Refreshes the generated blocks of README.md and docs/*.md (settings, CLI help, example replies
# of the app, reports/, bench/results.json, model cards) and writes no other file.
docs: $(STAMP)
	$(PY) -m service.docs

clean:
	rm -rf $(VENV) .mypy_cache .ruff_cache .pytest_cache
