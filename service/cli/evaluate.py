"""`ceci evaluate`: Tables I and II for a checkpoint and the baselines on the HM3D test scenes."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from model.data.dataset import DatasetError
from model.paths import DEFAULT_CHECKPOINT
from model.taxonomy.taxonomy import load_taxonomy
from service.cli.train import add_data_arguments, load_data

EXAMPLE = (
    "Example: ceci evaluate --checkpoint model/weights/ceci_default.pt --data ../shared/data "
    "--out reports"
)
# Summary fields that must agree between the checkpoint's training data and the evaluated data.
_SPLIT_KEYS = ("source_sha256", "metadata_sha256", "raw_mapping_sha256", "val_fraction", "seed")


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add `ceci evaluate`."""
    parser = subparsers.add_parser(
        "evaluate",
        help="evaluate a checkpoint and the baselines on the held-out test scenes",
        description=(
            "Fit the baselines (class prior, room context, room-type reference) on the train "
            "scenes, evaluate them and the checkpoint on the test scenes, and write report.md, "
            "report.json and the correlation heatmaps."
        ),
        epilog=EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT, metavar="PATH")
    add_data_arguments(parser)
    parser.add_argument("--out", type=Path, default=Path("reports"), metavar="DIR")
    parser.add_argument(
        "--sweep",
        type=Path,
        default=None,
        metavar="PATH",
        help="a sweep JSON from `ceci train --sweep-*` to include in the report",
    )
    parser.add_argument(
        "--train-command", default=None, help="the training command line, quoted in the report"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # torch-heavy imports stay here so `ceci --help` and other commands start fast
    from model.nn.checkpoint import CheckpointError, load_checkpoint
    from model.nn.predictor import Predictor
    from model.training.evaluate import evaluate_all, write_report

    try:
        taxonomy = load_taxonomy()
        predictor = Predictor.from_checkpoint(args.checkpoint, taxonomy=taxonomy)
        ckpt = load_checkpoint(args.checkpoint, taxonomy)
        ds = load_data(args)
        report: dict[str, Any] = evaluate_all(predictor, ds.train, ds.test, taxonomy)
    except (CheckpointError, DatasetError, ValueError) as exc:
        print(f"ceci evaluate: error: {exc}", file=sys.stderr)
        return 2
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
        "command": args.train_command,
    }
    if args.sweep is not None:
        report["sweep"] = json.loads(args.sweep.read_text(encoding="utf-8"))
    for path in write_report(report, taxonomy, args.out):
        print(f"wrote {path}")
    for t in report["targets"].values():
        print(f"{t['rule']}: CECI {t['ceci']:.4f} vs {t['reference']:.4f} met={t['met']}")
    return 0
