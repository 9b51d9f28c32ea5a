"""The evaluation report: report.json, report.md and its figures, generated from `evaluate_all`'s
result (never edited by hand). The proper scores are the headline; Tables I and II follow as
the comparison with the paper (`model.training.report_paper`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from model.taxonomy.taxonomy import Taxonomy
from model.training.plots import save_heatmaps, save_reliability
from model.training.scores import BINS, EPS

# Estimators drawn in the reliability diagrams.
OBJECT_CURVES = ("ceci", "previous", "class_prior", "room_context", "room_type")
ROOM_CURVES = ("ceci", "previous", "room_context", "room_type", "observed_base_rate")
ROOM_DIAGRAM_LEVEL = "0.2"  # the deletion level whose room reliability is drawn


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def jsonable(x: Any) -> Any:
    """Plain JSON values: arrays to lists, NaN/inf to None, numpy scalars to Python."""
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [jsonable(v) for v in x.tolist()]
    if isinstance(x, float | np.floating):
        return _finite(float(x))
    if isinstance(x, np.integer | np.bool_):
        return x.item()
    return x


def report_json(report: Mapping[str, Any]) -> str:
    """The report as JSON (NaN → null)."""
    return json.dumps(jsonable(dict(report)), indent=2, sort_keys=False) + "\n"


def fmt(x: Any, digits: int = 4) -> str:
    """A table cell: n/a for None, yes/no for booleans."""
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float) and not math.isfinite(x):
        return "n/a"
    return f"{x:.{digits}f}"


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"


def _header(cells: list[str]) -> list[str]:
    return [_row(cells), "|" + "---|" * len(cells)]


def score_table(
    scores: Mapping[str, Mapping[str, Any]], names: Mapping[str, str], cats: list[str]
) -> list[str]:
    """Rows: estimators; cells: Brier / log loss / ECE per category and for their mean."""
    lines = _header(["estimator", *cats, "mean over categories"])
    for key, per in scores.items():
        cells = [
            f"{fmt(per[c]['brier'], 3)} / {fmt(per[c]['log_loss'], 3)} / {fmt(per[c]['ece'], 3)}"
            for c in [*cats, "mean"]
        ]
        lines.append(_row([names.get(key, key), *cells]))
    lines.append(_row(["items", *(str(scores["ceci"][c]["rows"]) for c in [*cats, "mean"])]))
    return lines


def difference_tables(
    differences: Mapping[str, Mapping[str, Any]], names: Mapping[str, str], cats: list[str]
) -> list[str]:
    """Per metric: CECI − each other estimator, with its 95% scene-bootstrap interval."""
    lines: list[str] = []
    for metric, label in (("brier", "Brier"), ("log_loss", "log loss"), ("ece", "ECE")):
        lines += [f"{label}, CECI − estimator [95% interval]:", ""]
        lines += _header(["estimator", *cats, "mean"])
        for key, per in differences.items():
            cells = []
            for c in [*cats, "mean"]:
                d = per[c][metric]
                cells.append(f"{d['difference']:+.3f} [{d['low']:+.3f}, {d['high']:+.3f}]")
            lines.append(_row([names.get(key, key), *cells]))
        lines.append("")
    return lines


def _goal_lines(goals: Mapping[str, Any]) -> list[str]:
    lines = _header(["goal", "measured", "met"])
    for g in goals.values():
        if "levels" in g:
            measured = "; ".join(
                f"{float(lvl):.0%} deleted: "
                + (
                    f"{fmt(v['ceci'], 3)} vs {fmt(v['reference'], 3)}"
                    if not isinstance(v["ceci"], Mapping)
                    else ", ".join(
                        f"{c} {fmt(v['ceci'][c], 3)} vs {fmt(v['reference'][c], 3)}"
                        for c in v["ceci"]
                    )
                )
                for lvl, v in g["levels"].items()
            )
        elif isinstance(g["ceci"], Mapping):
            measured = ", ".join(
                f"{c} {fmt(v, 3)}"
                + (f" vs {fmt(g['reference'][c], 3)}" if "reference" in g else "")
                for c, v in g["ceci"].items()
            )
        else:
            measured = f"{fmt(g['ceci'], 3)} vs {fmt(g['reference'], 3)}"
        lines.append(_row([g["rule"], measured, fmt(bool(g["met"]))]))
    return lines


def proper_markdown(report: Mapping[str, Any], taxonomy: Taxonomy) -> list[str]:
    """The headline sections: object- and room-level proper scores, differences and goals."""
    proper = report["proper_scores"]
    boot = proper["bootstrap"]
    cats = list(taxonomy.categories)
    obj_names, room_names = report["object_names"], report["room_names"]
    obj = proper["objects"]
    lines = [
        "## Headline: proper scores of the success probabilities",
        "",
        "Each estimate is read as P(this object affords a), independently per affordance, and "
        "scored against the binary annotation of the object's raw name (a stool is both carried "
        "and stepped on). Per item (an object, or a room) the Brier score is Σ_a (p_a − y_a)² "
        "and the log loss Σ_a of the binary cross-entropy over the category's affordances "
        f"(p clipped to [{EPS:g}, 1 − {EPS:g}]), averaged over items; the expected calibration "
        f"error (ECE) bins all (p, y) pairs of a category into {BINS} equal-width bins and sums "
        "|mean p − frequency| weighted by the bins' shares. Lower is better for all three. "
        "The previous model answers with its distribution values (its definition of success). "
        f"Intervals: {boot['draws']} seeded bootstrap draws (seed {boot['seed']}) of the "
        f"{boot['scenes']} test scenes with replacement, the same draws for every estimator; "
        "the mean over categories is recomputed per draw.",
        "",
        f"Evaluated estimator: `{report['estimator']}`. "
        + (
            "The test graphs give the model each room's type (its HM3D region vote) as input; "
            "the rows 'room types withheld' run it on the same graphs without them."
            if report.get("room_types_input")
            else "The test graphs give the model no room types (one setting only)."
        ),
        "",
        "### Object level",
        "",
        "Cells: Brier / log loss / ECE.",
        "",
        *score_table(obj["scores"], obj_names, cats),
        "",
        "ECE has a floor from sampling alone: labels drawn as Bernoulli(p) from the evaluated "
        "estimator's own p, so that it is perfectly calibrated by construction, give it an ECE of "
        + ", ".join(
            f"{c} {fmt(v['median'], 3)} (95th percentile {fmt(v['q95'], 3)})"
            for c, v in obj["ece_if_calibrated"].items()
        )
        + f" (median of {next(iter(obj['ece_if_calibrated'].values()))['draws']} draws) on "
        "these test nodes. An ECE near those figures is what calibration can reach here.",
        "",
        *difference_tables(obj["differences"], obj_names, cats),
        "![object reliability](reliability_objects.png)",
        "",
        "### Room level",
        "",
        "P(room holds at least one object of the category that affords a | the graph), for every "
        "room, scored against the full graph's truth (a room holds a suitable object when one of "
        "its objects' annotations has the affordance; objects without an annotated sub-category "
        "count as not suitable). The graph the estimators see has a share of its nodes' worth "
        "of objects deleted at random (seeded per scene, as in training augmentation), so some "
        "rooms hold suitable objects that were not observed. The independence product "
        "1 − Π(1 − p_i) over a room's observed objects is 0 for a room with none. Room-level "
        "baselines are fitted on the training scenes (the room-context regression on copies "
        "with 0%, 20% and 50% deleted).",
        "",
    ]
    for level, entry in proper["rooms"].items():
        sc = entry["all"]["scores"]
        lines += [
            f"#### {float(level):.0%} deleted",
            "",
            "All rooms; cells: Brier / log loss / ECE.",
            "",
            *score_table(sc, room_names, cats),
            "",
            *difference_tables(entry["all"]["differences"], room_names, cats),
            "Brier on the rooms where an object of the category was observed (the rooms the "
            "independence product can order):",
            "",
            *_header(["estimator", *cats, "mean"]),
        ]
        obs = entry["observed"]["scores"]
        for key, per in obs.items():
            lines.append(
                _row(
                    [room_names.get(key, key), *(fmt(per[c]["brier"], 3) for c in [*cats, "mean"])]
                )
            )
        lines += [_row(["rooms", *(str(obs["ceci"][c]["rows"]) for c in [*cats, "mean"])]), ""]
    lines += [
        f"![room reliability](reliability_rooms.png) (rooms, {float(ROOM_DIAGRAM_LEVEL):.0%} "
        "deleted)",
        "",
        "## Goals (issue 12)",
        "",
        *_goal_lines(report["goals"]),
        "",
    ]
    return lines


def _last_sentence(last: Mapping[str, Any] | None) -> str:
    if not last:
        return ""
    return (
        f"; last shipped model: `{last['name']}` version {last['version']} "
        f"(sha256 `{last['sha256'][:16]}…`), on the proper scores"
    )


def report_markdown(report: Mapping[str, Any], taxonomy: Taxonomy) -> str:
    """The whole report as Markdown."""
    from model.training.report_paper import paper_markdown

    ck, prev = report["checkpoint"], report["previous_checkpoint"]
    lines = [
        "# CECI evaluation report",
        "",
        "Generated by `ceci evaluate` (never edited by hand).",
        "",
        f"Checkpoint: `{ck['name']}` version {ck['version']} (sha256 `{ck['sha256'][:16]}…`); "
        f"previous model: `{prev['name']}` version {prev['version']} "
        f"(sha256 `{prev['sha256'][:16]}…`){_last_sentence(report.get('last_checkpoint'))}.",
        f"Evaluated on {report['test_graphs']} held-out test graphs; "
        f"{report['results']['ceci']['nodes']} labelled nodes. Baselines are fitted on the "
        "training graphs only.",
        "",
    ]
    lines += [f"- {note}" for note in report.get("notes", [])]
    lines += ["", *proper_markdown(report, taxonomy)]
    if "robustness" in report:
        from model.training.robustness import robustness_markdown

        lines += robustness_markdown(report["robustness"])
    lines += paper_markdown(report, taxonomy)
    return "\n".join(lines) + "\n"


def save_figures(report: Mapping[str, Any], taxonomy: Taxonomy, out: Path) -> list[Path]:
    """The reliability diagrams (objects; rooms at ROOM_DIAGRAM_LEVEL) and the heatmaps."""
    proper = report["proper_scores"]
    obj = proper["objects"]["reliability"]
    paths = [
        save_reliability(
            {k: obj[k] for k in OBJECT_CURVES if k in obj},
            report["object_names"],
            "Object success probabilities: reliability on the test scenes",
            out / "reliability_objects.png",
        )
    ]
    level = proper["rooms"].get(ROOM_DIAGRAM_LEVEL) or next(iter(proper["rooms"].values()))
    rel = level["all"]["reliability"]
    paths.append(
        save_reliability(
            {k: rel[k] for k in ROOM_CURVES if k in rel},
            report["room_names"],
            "Room success probabilities: reliability on the test scenes "
            f"({level['deleted_fraction']:.0%} of objects deleted)",
            out / "reliability_rooms.png",
        )
    )
    paths += save_heatmaps(report["results"]["ceci"]["table_ii"], taxonomy, out, "fig2_ceci")
    return paths


def write_report(report: Mapping[str, Any], taxonomy: Taxonomy, out_dir: str | Path) -> list[Path]:
    """Write report.json, report.md and the figures into `out_dir`."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = save_figures(report, taxonomy, out)
    full = {**report, "figures": [p.name for p in figures]}
    full["heatmaps"] = [p.name for p in figures if p.name.startswith("fig2_")]
    (out / "report.json").write_text(report_json(full), encoding="utf-8")
    (out / "report.md").write_text(report_markdown(full, taxonomy), encoding="utf-8")
    return [out / "report.json", out / "report.md", *figures]
