"""The paper-comparison sections of the report: Tables I and II in both readings, why they
cannot be the headline (measured gaming checks), the old W(a) targets, the sweep and training."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from model.evaluation.paper_tables import PAPER_TABLE_I, PAPER_TABLE_II, READINGS
from model.evaluation.report_format import fmt, jsonable
from model.taxonomy.taxonomy import Taxonomy


def _sweep_runs(doc: Mapping[str, Any], stage: str = "") -> list[tuple[str, Mapping[str, Any]]]:
    runs = [(stage, r) for r in doc.get("runs", []) if isinstance(r, Mapping)]
    for key, value in doc.items():
        if isinstance(value, Mapping) and key != "chosen":
            runs += _sweep_runs(value, key)
    return runs


def sweep_table(doc: Mapping[str, Any]) -> list[str]:
    """Markdown rows for every run in a sweep document (runs may sit in named stages)."""
    lines = [
        "| stage | hidden | dropout | val loss | best epoch | epochs run |",
        "|---|---|---|---|---|---|",
    ]
    for stage, r in _sweep_runs(doc):
        lines.append(
            f"| {stage or '-'} | {r.get('hidden')} | {r.get('dropout')} | "
            f"{fmt(r.get('val_loss'), 5)} | {r.get('best_epoch')} | {r.get('epochs_run')} |"
        )
    if isinstance(doc.get("chosen"), Mapping):
        lines += ["", f"Chosen: {dict(doc['chosen'])}."]
    return lines


def paper_markdown(report: Mapping[str, Any], taxonomy: Taxonomy) -> list[str]:
    """Tables I and II for every estimator, the gaming checks, targets, sweep and training."""
    res = report["results"]
    names = report["estimator_names"]
    lines = [
        "## Comparison with the paper: Tables I and II",
        "",
        "The paper's tables compare each labelled node's per-category distribution with its "
        "ground truth normalized to a distribution. They stay here for the comparison with the "
        "paper; the next section says why they cannot be the headline.",
        "",
        *gaming_markdown(report),
        "### Table I: statistical distance (pooled over all labelled nodes)",
        "",
    ]
    for r, desc in READINGS.items():
        lines += [
            f"#### Reading {desc}",
            "",
            "| estimator | metric | mean | variance | skewness | kurtosis |",
            "|---|---|---|---|---|---|",
        ]
        for key, label in names.items():
            for m in ("wasserstein", "energy"):
                s = res[key]["table_i"][r][m]
                lines.append(
                    f"| {label} | {m} | {fmt(s['mean'])} | {fmt(s['variance'], 5)} | "
                    f"{fmt(s['skewness'])} | {fmt(s['kurtosis'])} |"
                )
        lines.append("")
    lines += [
        "Paper (Table I; a different dataset build, their own mapping and split, reading unknown):",
        "",
        "| metric | mean | variance | skewness | kurtosis |",
        "|---|---|---|---|---|",
    ]
    for m, s in PAPER_TABLE_I.items():
        lines.append(f"| {m} | {s['mean']} | {s['variance']} | {s['skewness']} | {s['kurtosis']} |")
    lines += ["", "### Per category: mean distances and node counts", ""]
    cats = list(taxonomy.categories)
    lines += [
        "| estimator | category | nodes | W (a) | E (a) | W (b) | E (b) |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, label in names.items():
        for c in cats:
            pc = res[key]["per_category"][c]
            lines.append(
                f"| {label} | {c} | {pc['nodes']} | {fmt(pc['wasserstein_indexed_mean'])} | "
                f"{fmt(pc['energy_indexed_mean'])} | {fmt(pc['wasserstein_samples_mean'])} | "
                f"{fmt(pc['energy_samples_mean'])} |"
            )
    lines += [
        "",
        "Mean Wasserstein (a) averaged over the 4 categories: "
        + ", ".join(
            f"{label} {fmt(res[key]['wasserstein_indexed_category_mean'])}"
            for key, label in names.items()
        )
        + ".",
        "",
        "### Table II: Frobenius norm of (predicted − ground-truth) room-presence correlations",
        "",
        "| category | " + " | ".join(names.values()) + " | paper |",
        "|---|" + "---|" * (len(names) + 1),
    ]
    for c in cats:
        row = [fmt(res[k]["table_ii"][c]["frobenius"]) for k in names]
        lines.append(f"| {c} | " + " | ".join(row) + f" | {PAPER_TABLE_II.get(c, 'n/a')} |")
    lines += [
        "",
        "Correlations are Pearson r between each affordance probability and the presence (0/1) of "
        "each of the 45 classes in the node's room, over the labelled test nodes of the category; "
        "undefined entries (constant columns) count as 0. The paper's figures come from a "
        "different dataset build.",
        "",
    ]
    for p in report.get("heatmaps", []):
        lines.append(f"![{Path(p).stem}]({Path(p).name})")
    lines += [
        "",
        "### Targets on mean Wasserstein (a), averaged over the 4 categories",
        "",
    ]
    lines += ["| target | CECI | reference | ratio | met |", "|---|---|---|---|---|"]
    for t in report["targets"].values():
        lines.append(
            f"| {t['rule']} | {fmt(t['ceci'])} | {fmt(t['reference'])} | "
            f"{fmt(t['ratio'], 3)} | {fmt(bool(t['met']))} |"
        )
    if report.get("sweep"):
        lines += ["", "## Hidden/dropout sweep (validation loss, masked MSE)", ""]
        lines += sweep_table(report["sweep"])
    for title, key in (("Training", "training"), ("Sweep details", "sweep")):
        if report.get(key):
            lines += [
                "",
                f"## {title}",
                "",
                "```json",
                json.dumps(jsonable(report[key]), indent=2),
                "```",
            ]
    return lines


def gaming_markdown(report: Mapping[str, Any]) -> list[str]:
    """Why Tables I/II cannot be the headline, with the gaming checks measured in this run."""
    res, game = report["results"], report["gaming"]

    def w(entry: Mapping[str, Any], reading: str) -> str:
        return fmt(entry["table_i"][reading]["wasserstein"]["mean"], 3)

    def wa_cat(entry: Mapping[str, Any]) -> str:
        return fmt(entry["wasserstein_indexed_category_mean"], 3)

    dist_brier = ", ".join(
        f"{c} {fmt(v.get('brier_distribution'), 3)}"
        for c, v in res["previous"]["per_category"].items()
    )
    return [
        "### Why Tables I and II cannot be the headline",
        "",
        "Neither reading of Table I is a proper score: the best value is not reached by the true "
        "probabilities, so an estimator can win it by being wrong. Measured in this run:",
        "",
        f"- Reading (b) compares the two vectors as multisets of values, ignoring which "
        f"affordance carries which mass: a constant [1, 0, 0] for every node (a one-hot vector "
        f"matches every one-hot truth as a multiset) scores W(b) "
        f"{w(game['constant_first'], 'samples')}, against {w(res['ceci'], 'samples')} for "
        f"CECI, {w(res['previous'], 'samples')} for the previous model and 0.152 in the paper.",
        f"- Reading (a) is a distance on the ordered affordance index, minimized by putting the "
        f"mass on a median rather than spreading it by probability: the previous model's argmax "
        f"as a one-hot vector scores W(a) {wa_cat(game['previous_argmax'])} (mean over "
        f"categories) against {wa_cat(res['previous'])} for its distribution; CECI's argmax "
        f"{wa_cat(game['ceci_argmax'])} against {wa_cat(res['ceci'])}. The same constant "
        f"[1, 0, 0] scores {wa_cat(game['constant_first'])} there.",
        "- Table II compares correlation patterns, not probabilities: a model can match them "
        "with miscalibrated values, and a constant prediction has no correlations at all.",
        "- The ground truth of both tables is the annotation normalized to a distribution "
        "(a stool is [0, 0.5, 0.5]), which caps any two-affordance object at 0.5 even where "
        "both uses are certain. Brier of the previous model's distribution against that "
        f"normalized truth: {dist_brier}.",
        "",
    ]
