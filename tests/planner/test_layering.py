"""planner/ must import neither torch nor FastAPI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_planner_imports_without_torch_or_fastapi() -> None:
    code = (
        "import json, sys, planner, planner.plan, planner.task, planner.travel_cost, "
        "planner.visit_order, planner.ranking, planner.candidates\n"
        "print(json.dumps(sorted(m for m in sys.modules "
        "if m.split('.')[0] in ('torch', 'fastapi', 'torch_geometric'))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert json.loads(out.stdout) == []
