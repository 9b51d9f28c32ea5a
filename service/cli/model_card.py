"""`ceci model-card PT`: (re)generate a checkpoint's model card from the checkpoint itself."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from service.cli.common import CliError, add_command, input_errors

EXAMPLE = """\
Example:
  ceci model-card model/weights/ceci_3.0.pt --report reports/report.json
"""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add `ceci model-card`."""
    parser = add_command(
        subparsers,
        "model-card",
        help="write a checkpoint's model card (generated, never edited by hand)",
        description="Write the model card of a checkpoint; with --report, also the test "
        "results of `ceci evaluate` for that checkpoint.",
        examples=EXAMPLE,
        func=run,
    )
    parser.add_argument("checkpoint", type=Path, metavar="PT", help="the checkpoint")
    for flag, text in (
        ("--report", "report.json of `ceci evaluate` on this checkpoint (default: none)"),
        ("--out", "where to write the card (default: PT with .json)"),
    ):
        parser.add_argument(flag, type=Path, default=None, metavar="JSON", help=text)


def run(args: argparse.Namespace) -> int:
    from model.evaluation.model_card import ModelCardError, write_model_card
    from model.nn.checkpoint import CheckpointError
    from model.taxonomy.taxonomy import load_taxonomy

    report = None
    if args.report is not None:
        try:
            report = json.loads(args.report.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise CliError(f"cannot read the report {str(args.report)!r}: {exc}") from exc
    with input_errors(CheckpointError, ModelCardError):
        path = write_model_card(args.checkpoint, load_taxonomy(), args.out, report)
    print(f"wrote {path}")
    return 0
