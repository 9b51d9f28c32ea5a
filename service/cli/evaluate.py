"""`ceci evaluate`: score a checkpoint, the previous model and the baselines on the test scenes."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from service.cli.common import (
    NON_NEGATIVE_INT,
    POSITIVE_INT,
    CliError,
    add_alias,
    add_command,
    add_data_options,
    add_model_path,
    add_options,
    check_outputs,
    input_errors,
    load_data,
    model_path,
)

DEFAULT_OUT = Path("runs") / "report"
DEFAULT_DRAWS = 1000
EXAMPLE = """\
Example:
  ceci evaluate --data ../shared/data --out reports

regenerates the committed reports/ for the shipped model (sweep included, from reports/sweep.json).
"""
# Summary fields that must agree between the checkpoint's training data and the evaluated data.
_SPLIT_KEYS = ("source_sha256", "metadata_sha256", "raw_mapping_sha256", "val_fraction", "seed")


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add `ceci evaluate`."""
    parser = add_command(
        subparsers,
        "evaluate",
        help="evaluate a checkpoint and the baselines on the held-out test scenes",
        description=(
            "Fit the baselines on the train scenes; score them, the checkpoint and the previous "
            "model on the test scenes (Brier, log loss, ECE with scene-bootstrap intervals; "
            "Tables I/II of the paper); write report.md, report.json and figures into --out."
        ),
        examples=EXAMPLE,
        func=run,
    )
    add_model_path(parser)
    add_alias(parser, "--checkpoint", "--model-path", metavar="PT")
    add = parser.add_argument
    for flag, text in (
        ("--previous-model-path", "the previous model (default: the shipped v1, else the default)"),
        ("--last-model-path", "the last shipped v2 (default: 2.2 unless --model-path; 'none': no)"),
    ):
        add(flag, type=Path, default=None, metavar="PT", help=text)
    add_options(
        parser,
        ("--bootstrap", POSITIVE_INT, DEFAULT_DRAWS, "N", "bootstrap draws over the test scenes"),
        ("--seed", NON_NEGATIVE_INT, 0, "N", "seed of the bootstrap and the deleted objects"),
    )
    add_data_options(parser, cache=True)
    add_options(parser, ("--out", Path, DEFAULT_OUT, "DIR", "folder of the report"))
    help_sweep = "a `ceci train --sweep-*` record to include (default: DIR/sweep.json if any)"
    add("--sweep", type=Path, default=None, metavar="JSON", help=help_sweep)
    add("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    from model.evaluation.evaluate import evaluate_all
    from model.evaluation.model_card import how_training_stopped
    from model.evaluation.report import write_report
    from model.nn.checkpoint import CheckpointError, load_checkpoint
    from model.nn.predictor import Predictor
    from model.paths import last_checkpoint
    from model.taxonomy.taxonomy import load_taxonomy

    sweep_path = args.sweep if args.sweep is not None else args.out / "sweep.json"
    sweep = _read_sweep(sweep_path) if args.sweep is not None or sweep_path.is_file() else None
    check_outputs([args.out / "report.md"], force=True)
    checkpoint = model_path(args.model_path)
    previous_path = args.previous_model_path or previous_default()
    last_path = args.last_model_path or last_checkpoint(checkpoint)
    if last_path is not None and str(last_path) == "none":
        last_path = None
    taxonomy = load_taxonomy()
    with input_errors(CheckpointError):
        predictor = Predictor.from_checkpoint(checkpoint, taxonomy=taxonomy)
        previous = Predictor.from_checkpoint(previous_path, taxonomy=taxonomy)
        last = Predictor.from_checkpoint(last_path, taxonomy=taxonomy) if last_path else None
        ckpt = load_checkpoint(checkpoint, taxonomy)
    ds = load_data(args, progress=not args.quiet)
    with input_errors(ValueError):
        report: dict[str, Any] = evaluate_all(
            predictor,
            ds.train,
            ds.test,
            taxonomy,
            previous,
            last=last,
            draws=args.bootstrap,
            seed=args.seed,
        )
    house = _example_house(args)
    if house is not None:
        from model.evaluation.robustness import shift_goal, unresolvable_shift
        from model.interop.extras import MissingExtraError

        try:
            shift = unresolvable_shift({"ceci": predictor, "previous": previous}, house)
        except MissingExtraError as exc:
            print(f"ceci evaluate: robustness section left out: {exc}", file=sys.stderr)
        else:
            report["robustness"] = shift
            report["goals"]["unresolvable_shift"] = shift_goal(shift)
    summary = ds.summary.to_dict()
    scenes = ", ".join(f"{k} {v}" for k, v in summary["scenes"].items())
    labelled = ", ".join(f"{k} {v}" for k, v in summary["labelled_nodes"]["test"].items())
    notes = [
        f"Scenes per split: {scenes} (test = HM3D `val` scenes, never seen in training).",
        f"Labelled test nodes per category: {labelled}.",
    ]
    trained_on = ckpt.data_summary
    differ = [k for k in _SPLIT_KEYS if trained_on.get(k) != summary.get(k)]
    if differ:
        notes.append(
            f"WARNING: the checkpoint was trained on data that differs in {differ}; "
            "the test scenes may overlap its training scenes."
        )
    report["notes"] = notes
    report["training"] = {
        "train_config": asdict(ckpt.train_config) if ckpt.train_config else None,
        "model_config": asdict(ckpt.config),
        "val_metrics": ckpt.val_metrics,
        "stopped": how_training_stopped(ckpt),
    }
    if sweep is not None:
        report["sweep"] = sweep
    for path in write_report(report, taxonomy, args.out):
        print(f"wrote {path}")
    for g in report["goals"].values():
        print(f"{g['rule']}: met={g['met']}")
    return 0


def _example_house(args: argparse.Namespace) -> Path | None:
    """The Matterport3D example house under the data directory, if it is there."""
    from model.paths import data_dir, mp3d_example_house

    root = data_dir(getattr(args, "data", None))
    house = mp3d_example_house(root) if root is not None else None
    return house if house is not None and house.is_file() else None


def previous_default() -> Path:
    """The previous shipped model: v1 (`V1_CHECKPOINT`) when present, else the default."""
    from model.paths import DEFAULT_CHECKPOINT, V1_CHECKPOINT

    return V1_CHECKPOINT if V1_CHECKPOINT.is_file() else DEFAULT_CHECKPOINT


def _read_sweep(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CliError(f"cannot read the sweep record {str(path)!r}: {exc}") from exc
