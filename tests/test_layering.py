"""Imports run one way: service → planner → model, and the planner sees only the torch-free core.

The import-linter contracts in pyproject.toml (`make lint`) state the layering on the static
import graph. These checks confirm it at run time: every module of a package is imported in a
clean interpreter, and the modules it loaded are listed.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Sub-packages of `model` that the planner may use: the graph core and the taxonomy.
MODEL_HEAVY = ("model.data", "model.nn", "model.training", "model.evaluation", "model.interop")
HTTP = ("fastapi", "starlette", "uvicorn")


def modules_of(package: str) -> list[str]:
    """Every module under `package`: its `__init__` and each `.py` file below it, less the
    `__main__` scripts (importing one runs it)."""
    base = ROOT.joinpath(*package.split("."))
    names = []
    for path in sorted(base.rglob("*.py")):
        if path.name == "__main__.py":
            continue
        parts = path.relative_to(ROOT).with_suffix("").parts
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def loaded(package: str, prefixes: tuple[str, ...]) -> list[str]:
    """Modules under any of `prefixes` that importing every module of `package` loads, in a
    fresh interpreter."""
    code = (
        "import importlib, json, sys\n"
        f"for m in {modules_of(package)!r}: importlib.import_module(m)\n"
        f"prefixes = {prefixes!r}\n"
        "print(json.dumps(sorted({m.split('.')[0] if not m.startswith('model.') else "
        "'.'.join(m.split('.')[:2]) for m in sys.modules "
        "if any(m == p or m.startswith(p + '.') for p in prefixes)})))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    result: list[str] = json.loads(out.stdout)
    return result


def test_modules_of_lists_the_files_below_a_package() -> None:
    names = modules_of("planner")
    assert "planner" in names and "planner.plan" in names
    assert "planner.visit_order.heuristic" in names


@pytest.mark.parametrize("package", ["model.graph", "model.taxonomy"])
def test_graph_core_and_taxonomy_are_torch_free(package: str) -> None:
    forbidden = ("torch", "torch_geometric", "planner", "service", *HTTP, *MODEL_HEAVY)
    assert loaded(package, forbidden) == []


def test_model_never_imports_http_or_upper_layers() -> None:
    assert loaded("model", (*HTTP, "planner", "service")) == []


def test_planner_uses_only_the_graph_core_and_taxonomy() -> None:
    forbidden = ("torch", "torch_geometric", "service", *HTTP, *MODEL_HEAVY)
    assert loaded("planner", forbidden) == []


def test_serving_never_imports_torch_geometric() -> None:
    assert loaded("service", ("torch_geometric",)) == []


def test_cli_parser_starts_without_torch() -> None:
    code = (
        "import sys; from service.cli.main import build_parser; build_parser(); "
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
