"""`ceci train`: train the CECI network on the HM3D dataset; write a checkpoint and its model card."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from model.nn.config import ModelConfig, TrainConfig
from service.cli.common import (
    NON_NEGATIVE_FLOAT,
    NON_NEGATIVE_INT,
    POSITIVE_FLOAT,
    POSITIVE_INT,
    CliError,
    add_command,
    add_data_options,
    check_outputs,
    checked,
    input_errors,
    load_data,
)

DEFAULT_OUT = Path("runs") / "ceci.pt"
DEFAULT_SWEEP_OUT = Path("runs") / "sweep.json"
EXAMPLE = """\
Examples:
  ceci train --data ../shared/data --out runs/ceci.pt --name ceci-hm3d --version 1
  ceci train --data ../shared/data --sweep-hidden 32,64,128 --sweep-dropout 0,0.1,0.3 \\
      --sweep-out runs/sweep.json --epochs 60

The checkpoint's model card is written beside it (runs/ceci.json). A file that git tracks (such
as the shipped model/weights/ceci_default.pt) is overwritten only with --force.
"""
_M, _T = ModelConfig(), TrainConfig()


def _list_of(kind: Callable[[str], Any]) -> Callable[[str], list[Any]]:
    """An argparse `type`: comma-separated values, each parsed by `kind`."""

    def parse(text: str) -> list[Any]:
        return [kind(v) for v in text.split(",") if v.strip()]

    return parse


DROPOUT = checked(float, 0.0, 1.0, open_high=True)


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add `ceci train`."""
    parser = add_command(
        subparsers,
        "train",
        help="train the CECI network and write a checkpoint and its model card",
        description=(
            "Train the 9-layer GCN on the HM3D train scenes with early stopping on the "
            "validation scenes, and write a checkpoint at the best validation epoch plus its "
            "model card (<out>.json). With --sweep-hidden/--sweep-dropout, train once per pair "
            "and write their validation losses instead."
        ),
        examples=EXAMPLE,
        func=run,
    )
    add_data_options(parser, cache=True)
    parser.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_OUT,
        metavar="PT",
        help="the checkpoint to write; its card goes to the same path with .json "
        "(default: %(default)s)",
    )
    parser.add_argument(
        "--force", action="store_true", help="overwrite --out even if git tracks it"
    )
    parser.add_argument(
        "--epochs",
        type=POSITIVE_INT,
        default=_T.epochs,
        metavar="N",
        help="most epochs to train (default: %(default)s)",
    )
    parser.add_argument(
        "--patience",
        type=POSITIVE_INT,
        default=_T.patience,
        metavar="N",
        help="stop after this many epochs without a lower validation loss (default: %(default)s)",
    )
    parser.add_argument(
        "--lr",
        type=POSITIVE_FLOAT,
        default=_T.lr,
        help="Adam learning rate (default: %(default)s)",
    )
    parser.add_argument(
        "--lr-decay",
        type=NON_NEGATIVE_FLOAT,
        default=_T.lr_decay,
        metavar="D",
        help="per optimizer step: lr_t = lr / (1 + D·t) (default: %(default)s)",
    )
    parser.add_argument(
        "--batch-size",
        type=POSITIVE_INT,
        default=_T.batch_size,
        metavar="GRAPHS",
        help="graphs per batch (default: %(default)s)",
    )
    parser.add_argument(
        "--seed",
        type=NON_NEGATIVE_INT,
        default=_T.seed,
        metavar="N",
        help="seed of the weights, dropout and batch order (default: %(default)s)",
    )
    parser.add_argument(
        "--threads",
        type=POSITIVE_INT,
        default=_T.threads,
        metavar="N",
        help="torch threads (default: %(default)s)",
    )
    parser.add_argument(
        "--hidden",
        type=POSITIVE_INT,
        default=_M.hidden,
        metavar="N",
        help="width of every hidden layer (default: %(default)s)",
    )
    parser.add_argument(
        "--layers",
        type=POSITIVE_INT,
        default=_M.layers,
        metavar="N",
        help="GCNConv layers (default: %(default)s)",
    )
    parser.add_argument(
        "--dropout",
        type=DROPOUT,
        default=_M.dropout,
        metavar="P",
        help="dropout probability after every layer but the last, in [0, 1) (default: %(default)s)",
    )
    parser.add_argument(
        "--name", default="ceci-hm3d", help="model name in the checkpoint (default: %(default)s)"
    )
    parser.add_argument(
        "--version", default="1", help="model version in the checkpoint (default: %(default)s)"
    )
    parser.add_argument(
        "--sweep-hidden",
        type=_list_of(POSITIVE_INT),
        default=None,
        metavar="N,N,...",
        help="sweep: hidden widths to try (default: no sweep)",
    )
    parser.add_argument(
        "--sweep-dropout",
        type=_list_of(DROPOUT),
        default=None,
        metavar="P,P,...",
        help="sweep: dropout probabilities to try (default: no sweep)",
    )
    parser.add_argument(
        "--sweep-out",
        type=Path,
        default=DEFAULT_SWEEP_OUT,
        metavar="JSON",
        help="sweep: where to write the validation losses (default: %(default)s)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    # torch-heavy imports stay here so `ceci --help` and other commands start fast
    from model.nn.checkpoint import save_checkpoint
    from model.taxonomy.taxonomy import load_taxonomy
    from model.training.model_card import card_path, write_model_card
    from model.training.train import TrainingError, sweep, train

    sweeping = bool(args.sweep_hidden or args.sweep_dropout)
    outputs = [args.sweep_out] if sweeping else [args.out, card_path(args.out)]
    check_outputs(outputs, force=args.force)
    taxonomy = load_taxonomy()
    try:
        model_config = ModelConfig(
            num_labels=len(taxonomy.input_labels),
            num_outputs=taxonomy.num_outputs,
            hidden=args.hidden,
            layers=args.layers,
            dropout=args.dropout,
        )
        train_config = TrainConfig(
            epochs=args.epochs,
            lr=args.lr,
            lr_decay=args.lr_decay,
            batch_size=args.batch_size,
            patience=args.patience,
            seed=args.seed,
            threads=args.threads,
        )
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    ds = load_data(args, progress=not args.quiet)
    if sweeping:
        with input_errors(TrainingError):
            rows = sweep(
                ds.train,
                ds.val,
                taxonomy,
                model_config,
                train_config,
                args.sweep_hidden or [args.hidden],
                args.sweep_dropout or [args.dropout],
                progress=not args.quiet,
            )
        doc = {"train_config": asdict(train_config), "layers": args.layers, "runs": rows}
        args.sweep_out.parent.mkdir(parents=True, exist_ok=True)
        args.sweep_out.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        for r in rows:
            print(json.dumps(r))
        print(f"wrote {args.sweep_out}")
        return 0
    with input_errors(TrainingError):
        result = train(
            ds.train, ds.val, taxonomy, model_config, train_config, progress=not args.quiet
        )
    path = save_checkpoint(
        args.out,
        result.model,
        taxonomy,
        train_config=train_config,
        data_summary=ds.summary.to_dict(),
        val_metrics=result.val_metrics(),
        name=args.name,
        version=args.version,
    )
    card = write_model_card(path, taxonomy, card_path(path))
    if args.quiet:  # otherwise the progress bar closed with it
        print(result.stop_summary(), file=sys.stderr)
    print(json.dumps({**result.val_metrics(), "wall_s": round(result.wall_s, 1)}))
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB) and its model card {card}")
    return 0
