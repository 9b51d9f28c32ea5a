"""`--no-labels` and `--explain` on `ceci affordance` and `ceci plan`."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from service.cli.main import main
from tests.service.support import CHECKPOINT, EXAMPLE_GRAPH


def ceci(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main([*args, "--model-path", str(CHECKPOINT)])
    out, err = capsys.readouterr()
    return code, out, err


def test_no_labels_drops_the_source_column(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = ceci(capsys, "affordance", str(EXAMPLE_GRAPH))
    assert code == 0 and out.splitlines()[0].split()[4] == "source"
    code, out, _ = ceci(capsys, "affordance", str(EXAMPLE_GRAPH), "--no-labels")
    assert code == 0 and "source" not in out.splitlines()[0]


def test_explain_prints_why_under_each_object(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = ceci(capsys, "affordance", str(EXAMPLE_GRAPH), "--no-labels", "--explain")
    assert code == 0
    lines = out.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("chair_1 "))
    assert lines[i + 1].strip().startswith("why dragged: ")
    assert "desk_1 (desk, 1 more alike)" in lines[i + 1]


def test_plan_explain_prints_and_draws_the_reasons(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    png = tmp_path / "plan.png"
    code, out, _ = ceci(
        capsys,
        "plan",
        str(EXAMPLE_GRAPH),
        "fetch a chair to drag",
        "--start",
        "corridor",
        "--no-labels",
        "--explain",
        "--png",
        str(png),
    )
    assert code == 0
    assert re.search(r"^  chair_1: why dragged: [+-]0\.\d{3} \w+ \(", out, re.MULTILINE)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plan_reason_lines_come_from_the_explanations() -> None:
    from service.cli.affordance import reason_lines

    plan = {
        "task": {"category": "chair", "affordance": "dragged"},
        "targets": [{"id": "c1"}, {"id": "c2"}],
        "affordances": [
            {
                "id": "c1",
                "affordances": {"dragged": 0.9},
                "explanation": {
                    "reasons": [
                        {"node": "d", "label": "desk", "effect": {"dragged": 0.2}},
                        {"node": "t", "label": "tv", "effect": {"dragged": -0.0001}},
                    ],
                    "context_nodes": 2,
                    "label_effect": {"dragged": 0.3},
                },
            },
            {"id": "c2", "affordances": {"dragged": 0.5}},
        ],
    }
    assert reason_lines(plan) == {"c1": "+0.30 label\n+0.20 desk"}


def test_explain_over_the_bound_is_a_usage_error(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from model.nn.explain import ExplainConfig
    from model.nn.labelled import LabelOptions

    real = LabelOptions.__init__

    def small(self: LabelOptions) -> None:
        real(self)
        self.explain_config = ExplainConfig(max_nodes=5)

    monkeypatch.setattr(LabelOptions, "__init__", small)
    code, _, err = ceci(capsys, "affordance", str(EXAMPLE_GRAPH), "--explain")
    assert code == 2
    assert "ceci affordance: error:" in err and "CECI_EXPLAIN_MAX_NODES" in err
