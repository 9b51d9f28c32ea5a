"""Model cards: what a checkpoint is, generated from the checkpoint itself (never hand-edited)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

from model.files import file_sha256, write_atomic
from model.nn.checkpoint import CheckpointState, load_checkpoint_state, stop_summary
from model.nn.config import ContextConfig, ModelConfig
from model.taxonomy.taxonomy import Taxonomy

GENERATED = (
    "Generated from the checkpoint by `ceci model-card` (or `ceci train`); do not edit by hand."
)
HM3D_TERMS = (
    "Trained on HM3D-Semantics v0.2 annotation statistics "
    "(matterport/habitat-matterport-3dresearch): academic, non-commercial use only. The weights "
    "are derived from that data and carry its terms."
)
NO_DATA_TERMS = "The checkpoint records no HM3D provenance: check the terms of its training data."


class ModelCardError(ValueError):
    """The evaluation report given for a card belongs to another checkpoint or is malformed."""


def card_path(checkpoint: str | Path) -> Path:
    """Where the card of `checkpoint` goes: beside it, with `.json` (`ceci_3.0.json`)."""
    return Path(checkpoint).with_suffix(".json")


def architecture(config: ModelConfig | ContextConfig) -> str:
    """The network in one line, from its config."""
    if isinstance(config, ContextConfig):
        unknown = (
            "objects with no class left out"
            if config.unknown == "drop"
            else "objects with no class counted as one more class"
        )
        term = (
            ", plus a learned success logit per (class, room type) where the room has a type"
            if config.class_type_term
            else ""
        )
        if config.composite_room_types:
            term += "; a composite room label (a tie of types) reads as the mean of its types"
        if config.evidence:
            term += (
                "; reads the known outcomes (named sub-categories, inspections) of the other "
                "objects of its category in its room and building, never its own, and a known "
                "afforder makes its room certain (trained with a random share of each graph's "
                "labelled objects revealed)"
            )

        return (
            f"hierarchical message passing (v2): log1p class counts of each room and building "
            f"({config.count_columns} classes; {unknown}), an optional room type "
            f"({config.num_room_types} types) and the object's class embedding through "
            f"two-layer ReLU MLPs of width {config.hidden} (dropout {config.dropout})"
            f"{term}; heads: "
            "per-category softmax distribution, per-affordance success sigmoid, per-room "
            "P(holds >= 1 object of the category that affords it) sigmoid; calibrated by "
            "per-output Platt maps fitted on out-of-fold predictions"
        )
    return (
        f"{config.layers} x GCNConv (one-hot over {config.num_labels} input labels, undirected "
        "contains edges + self-loops), BatchNorm1d+ReLU+dropout between; per-category softmax"
    )


def _train_config(config: Any, tc: Any) -> dict[str, Any] | None:
    """The training settings that applied (the reveal share only to a network reading evidence)."""
    if tc is None:
        return None
    out = asdict(tc)
    if not getattr(config, "evidence", False):
        out.pop("reveal_none", None)
    return out


OUTPUTS = {
    "gcn": "affordances (per-category distribution); success = the distribution's values and "
    "rooms = the independence product 1 - prod(1 - p_i) over observed objects (derived)",
    "context": "affordances (per-category distribution, for the paper comparison), success "
    "(calibrated P(object affords a)) and rooms (calibrated P(room holds >= 1 object of the "
    "category that affords a), every room, observed or not)",
}


def calibration_summary(calibration: Mapping[str, Any]) -> dict[str, Any]:
    """Per head: adopted or not, and the out-of-fold scores before and after (cross-fitted)."""
    out: dict[str, Any] = {}
    for head, c in calibration.items():
        if isinstance(c, Mapping):
            out[head] = {
                k: c.get(k)
                for k in ("adopted", "out_of_fold_raw", "out_of_fold_calibrated")
                if k in c
            }
    return out


def how_training_stopped(ckpt: CheckpointState) -> str | None:
    """`stop_summary` of what the checkpoint recorded: its training configuration and the
    best and last epochs of its stored training history (None when it has none)."""
    tc, metrics = ckpt.train_config, ckpt.val_metrics
    best, ran = metrics.get("best_epoch"), metrics.get("epochs_run")
    if tc is None or not isinstance(best, int) or not isinstance(ran, int):
        return None
    return stop_summary(best, ran, tc.epochs, tc.patience)


def model_card(
    checkpoint: str | Path, taxonomy: Taxonomy, report: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """The card of `checkpoint` (checked against `taxonomy`), plus the test results of
    `report` when given. Raises CheckpointError, or ModelCardError for a foreign report."""
    path = Path(checkpoint)
    ckpt = load_checkpoint_state(path, taxonomy)
    sha = file_sha256(path)
    training: dict[str, Any] = dict(ckpt.val_metrics)
    stopped = how_training_stopped(ckpt)
    if stopped is not None:
        training["stopped"] = stopped
    tc = ckpt.train_config
    card: dict[str, Any] = {
        "generated": GENERATED,
        "name": ckpt.name,
        "version": ckpt.version,
        "file": path.name,
        "sha256": sha,
        "size_bytes": path.stat().st_size,
        "architecture": architecture(ckpt.config),
        "network": ckpt.architecture,
        "outputs": OUTPUTS[ckpt.architecture],
        "model_config": asdict(ckpt.config),
        "train_config": _train_config(ckpt.config, tc),
        "training": training,
        "taxonomy_sha256": ckpt.taxonomy_sha256,
        "data": ckpt.data_summary,
        "data_terms": HM3D_TERMS if "source_sha256" in ckpt.data_summary else NO_DATA_TERMS,
    }
    if ckpt.is_context:
        card["room_types"] = list(ckpt.room_types)
        card["calibration"] = calibration_summary(ckpt.calibration)
    if report is not None:
        card["evaluation"] = evaluation_summary(report, sha)
    return card


def evaluation_summary(report: Mapping[str, Any], sha256: str) -> dict[str, Any]:
    """The headline test results of an evaluation report of the checkpoint `sha256`."""
    try:
        evaluated = report["checkpoint"]["sha256"]
        results = report["results"]
        summary = {
            "test_graphs": report["test_graphs"],
            "labelled_test_nodes": results["ceci"]["nodes"],
            "wasserstein_indexed_category_mean": {
                k: r["wasserstein_indexed_category_mean"] for k, r in results.items()
            },
            "targets_met": {k: t["met"] for k, t in report["targets"].items()},
        }
    except (KeyError, TypeError) as exc:
        raise ModelCardError(f"not an evaluation report of `ceci evaluate`: {exc!r}") from exc
    if evaluated != sha256:
        raise ModelCardError(
            f"the report evaluates checkpoint {str(evaluated)[:12]}…, not this one "
            f"({sha256[:12]}…); run `ceci evaluate` on this checkpoint first"
        )
    return summary


def card_json(card: Mapping[str, Any]) -> str:
    """The card as written to disk (indented JSON, key order kept, final newline)."""
    return json.dumps(card, indent=2, ensure_ascii=False) + "\n"


def write_model_card(
    checkpoint: str | Path,
    taxonomy: Taxonomy,
    out: str | Path | None = None,
    report: Mapping[str, Any] | None = None,
) -> Path:
    """Write the card of `checkpoint` to `out` (default: `card_path(checkpoint)`)."""
    target = Path(out) if out is not None else card_path(checkpoint)
    target.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(target, card_json(model_card(checkpoint, taxonomy, report)))
    return target
