"""The headline sections of the report: object- and room-level proper scores, their
bootstrap differences and the goals."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from model.evaluation.report_format import fmt, header, row
from model.evaluation.scores import BINS, EPS
from model.taxonomy.taxonomy import Taxonomy

ROOM_DIAGRAM_LEVEL = "0.2"  # the deletion level whose room reliability is drawn


def score_table(
    scores: Mapping[str, Mapping[str, Any]], names: Mapping[str, str], cats: list[str]
) -> list[str]:
    """Rows: estimators; cells: Brier / log loss / ECE per category and for their mean."""
    lines = header(["estimator", *cats, "mean over categories"])
    for key, per in scores.items():
        cells = [
            f"{fmt(per[c]['brier'], 3)} / {fmt(per[c]['log_loss'], 3)} / {fmt(per[c]['ece'], 3)}"
            for c in [*cats, "mean"]
        ]
        lines.append(row([names.get(key, key), *cells]))
    lines.append(row(["items", *(str(scores["ceci"][c]["rows"]) for c in [*cats, "mean"])]))
    return lines


METRIC_LABELS = {"brier": "Brier", "log_loss": "log loss", "ece": "ECE"}


def difference_tables(
    differences: Mapping[str, Mapping[str, Any]],
    names: Mapping[str, str],
    cats: list[str],
    metrics: tuple[str, ...] = tuple(METRIC_LABELS),
) -> list[str]:
    """Per metric: CECI − each other estimator, with its 95% scene-bootstrap interval."""
    lines: list[str] = []
    for metric in metrics:
        label = METRIC_LABELS[metric]
        lines += [f"{label}, CECI − estimator [95% interval]:", ""]
        lines += header(["estimator", *cats, "mean"])
        for key, per in differences.items():
            cells = []
            for c in [*cats, "mean"]:
                d = per[c][metric]
                cells.append(f"{d['difference']:+.3f} [{d['low']:+.3f}, {d['high']:+.3f}]")
            lines.append(row([names.get(key, key), *cells]))
        lines.append("")
    return lines


def _goal_lines(goals: Mapping[str, Any]) -> list[str]:
    lines = header(["goal", "measured", "met"])
    for g in goals.values():
        if "misses" in g:
            measured = "; ".join(
                f"{float(lvl):.0%} revealed: " + ("; ".join(m) if m else "all hold")
                for lvl, m in g["misses"].items()
            )
        elif "levels" in g:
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
        lines.append(row([g["rule"], measured, fmt(bool(g["met"]))]))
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
        "its objects' annotations has the affordance; a room's category is left out where it "
        "holds an object of the category without an annotated sub-category and no positive, "
        "since that object may afford it). The graph the estimators see has a share of its nodes' worth "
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
            *header(["estimator", *cats, "mean"]),
        ]
        obs = entry["observed"]["scores"]
        for key, per in obs.items():
            lines.append(
                row([room_names.get(key, key), *(fmt(per[c]["brier"], 3) for c in [*cats, "mean"])])
            )
        lines += [row(["rooms", *(str(obs["ceci"][c]["rows"]) for c in [*cats, "mean"])]), ""]
    lines += [
        f"![room reliability](reliability_rooms.png) (rooms, {float(ROOM_DIAGRAM_LEVEL):.0%} "
        "deleted)",
        "",
        "## Goals",
        "",
        *_goal_lines(report["goals"]),
        "",
    ]
    return lines
