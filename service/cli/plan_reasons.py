"""`ceci plan --png --explain`: each target's top reasons, as text placed beside it on the plot."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from service.cli.affordance import top_reasons

REASONS_PER_TARGET = 2


def reason_lines(plan: Mapping[str, Any], limit: int = REASONS_PER_TARGET) -> dict[str, str]:
    """Target id → its top reasons for the task's affordance, one per line (`+0.17 tv_1`)."""
    aff = str(plan["task"]["affordance"])
    nodes = {str(n["id"]): n for n in plan.get("affordances", [])}
    out: dict[str, str] = {}
    for t in plan["targets"]:
        explanation = nodes.get(str(t["id"]), {}).get("explanation")
        if not explanation:
            continue
        lines = [
            f"{r['effect'][aff]:+.2f} {r['label']}" for r in top_reasons(explanation, aff, limit)
        ]
        label = explanation.get("label_effect")
        if label is not None and abs(label.get(aff, 0.0)) >= 5e-3:
            lines.insert(0, f"{label[aff]:+.2f} label")
        if lines:
            out[str(t["id"])] = "\n".join(lines[:limit])
    return out
