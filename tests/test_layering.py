"""Imports run one way: service → planner → model, and the planner sees only the torch-free core.

Each check imports a package in a clean interpreter and lists the forbidden modules it loaded.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

# Sub-packages of `model` that the planner may use: the graph core and the taxonomy.
PLANNER_MAY_USE = ("model.graph", "model.taxonomy")
MODEL_HEAVY = ("model.data", "model.nn", "model.training", "model.interop")


def loaded(module: str, prefixes: tuple[str, ...]) -> list[str]:
    """Modules under any of `prefixes` that importing `module` loads, in a fresh interpreter."""
    code = (
        "import importlib, json, sys\n"
        f"importlib.import_module({module!r})\n"
        f"prefixes = {prefixes!r}\n"
        "print(json.dumps(sorted(m for m in sys.modules "
        "if any(m == p or m.startswith(p + '.') for p in prefixes))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    result: list[str] = json.loads(out.stdout)
    return result


@pytest.mark.parametrize("module", ["model.graph", "model.taxonomy"])
def test_graph_core_and_taxonomy_are_torch_free(module: str) -> None:
    forbidden = ("torch", "torch_geometric", "fastapi", "planner", "service", *MODEL_HEAVY)
    assert loaded(module, forbidden) == []


def test_model_never_imports_http_or_upper_layers() -> None:
    for module in ("model.graph", "model.taxonomy", "model.data", "model.nn", "model.training"):
        assert loaded(module, ("fastapi", "starlette", "uvicorn", "planner", "service")) == []


def test_planner_uses_only_the_graph_core_and_taxonomy() -> None:
    forbidden = ("torch", "torch_geometric", "fastapi", "starlette", "service", *MODEL_HEAVY)
    assert loaded("planner", forbidden) == []


def test_cli_parser_starts_without_torch() -> None:
    code = (
        "import sys; from service.cli.main import build_parser; build_parser(); "
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
