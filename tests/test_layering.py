"""Imports run one way: service → planner → model. Checked in a clean interpreter."""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.parametrize(
    ("module", "forbidden"),
    [
        ("model.scene_graph", ("torch", "fastapi", "planner", "service")),
        ("model.taxonomy", ("torch", "fastapi", "planner", "service")),
        ("model", ("fastapi", "planner", "service")),
        ("planner", ("torch", "fastapi", "service")),
    ],
)
def test_import_direction(module: str, forbidden: tuple[str, ...]) -> None:
    code = (
        f"import sys, importlib; importlib.import_module({module!r}); "
        f"print(','.join(m for m in {forbidden!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"{module} imported {out.stdout.strip()}"


def test_cli_parser_starts_without_torch() -> None:
    code = (
        "import sys; from service.cli import build_parser; build_parser(); "
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
