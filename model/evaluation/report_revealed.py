"""The report's section on hidden objects with some objects revealed: scores, differences and the
two calibration checks."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from model.evaluation.report_format import fmt, header, row
from model.evaluation.report_proper import difference_tables, score_table
from model.taxonomy.taxonomy import Taxonomy


def _checks(entry: Mapping[str, Any], cats: list[str]) -> list[str]:
    """Rows: categories; cells: mean(y − p) per affordance and the slope, with intervals."""
    lines = header(["category", "mean(y − p) per affordance [95% interval]", "slope [95%]"])
    for c in cats:
        bias = entry["bias"]["ceci"][c]
        cells = "; ".join(
            f"{a} {v['mean']:+.3f} [{v['low']:+.3f}, {v['high']:+.3f}]"
            + ("" if v["holds"] else " ✗")
            for a, v in bias.items()
        )
        s = entry["slope"]["ceci"][c]
        slope = f"{fmt(s['slope'], 2)} [{fmt(s['low'], 2)}, {fmt(s['high'], 2)}]"
        lines.append(row([c, cells, slope + ("" if s["holds"] else " ✗")]))
    return lines


def revealed_markdown(report: Mapping[str, Any], taxonomy: Taxonomy) -> list[str]:
    """The section, one part per share revealed."""
    revealed = report.get("revealed")
    if not revealed:
        return []
    names = report["revealed_names"]
    cats = list(taxonomy.categories)
    boot = revealed["bootstrap"]
    lines = [
        "## Hidden objects, with some objects' truth known",
        "",
        "A share of each test graph's labelled objects is revealed at random (as named "
        "sub-categories or inspections reveal them): their annotation becomes a known outcome "
        f"that a network reading evidence takes as input. {revealed['reveal_draws']} seeded "
        "reveals per scene and share; every estimator is scored on the hidden labelled objects "
        "only (success Brier / log loss / ECE; Brier and log loss sum over the category's "
        "affordances). The last shipped model reads no other object's truth. Calibration is "
        "checked by two tests with power: per affordance, the scene-bootstrap 95% interval of "
        "mean(y − p) holds 0; per category, that of the recalibration slope (logistic regression "
        f"of y on logit p) holds 1 ({boot['draws']} draws for the differences and mean(y − p), "
        f"{boot['slope_draws']} for the slope; ✗ marks a miss).",
        "",
    ]
    for level, entry in revealed["levels"].items():
        lines += [
            f"### {float(level):.0%} revealed",
            "",
            *score_table(entry["scores"], names, cats),
            "",
            *difference_tables(entry["differences"], names, cats, metrics=("brier", "log_loss")),
            "Calibration of the evaluated checkpoint:",
            "",
            *_checks(entry, cats),
            "",
        ]
    return lines
