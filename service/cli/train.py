"""`ceci train`: train the CECI network on the HM3D dataset; write a checkpoint and its model card.

The default architecture is v2 (`context`: distributions, calibrated success probabilities and
room-level estimates; `model.training.calibrated_run`); `--architecture gcn` trains the paper's
v1 GCN (distributions only; `model.training.gcn`). v2 training also runs under `torchrun` (DDP
over gloo, CPU), with the same result as one process up to float rounding; rank 0 writes the
outputs.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from model.nn.config import (
    UNKNOWN_MODES,
    ContextConfig,
    ContextTrainConfig,
    ModelConfig,
    TrainConfig,
)
from service.cli.common import (
    NON_NEGATIVE_FLOAT,
    NON_NEGATIVE_INT,
    POSITIVE_FLOAT,
    POSITIVE_INT,
    PROBABILITY,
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
ARCHITECTURES = ("context", "gcn")
EXAMPLE = """\
Examples:
  ceci train --data ../shared/data --out runs/ceci.pt --name ceci-hm3d --version 2.2
  torchrun --standalone --nproc-per-node 2 -m service.cli.main train --dataset \\
      artifacts/hm3d_dataset.npz --out runs/ceci.pt
  ceci train --architecture gcn --out runs/ceci_1.pt --version 1
  ceci train --data ../shared/data --sweep-hidden 32,64,128 --sweep-dropout 0,0.3,0.5 \\
      --sweep-out runs/sweep.json

The checkpoint's model card is written beside it (runs/ceci.json). A file that git tracks (such
as the shipped model/weights/ceci_2.2.pt) is overwritten only with --force.
"""
_M, _T = ModelConfig(), TrainConfig()
_C, _CT = ContextConfig(), ContextTrainConfig()
# Flags whose default depends on the architecture: flag dest → (context default, gcn default).
DEFAULTS: dict[str, tuple[Any, Any]] = {
    "epochs": (_CT.epochs, _T.epochs),
    "patience": (_CT.patience, _T.patience),
    "lr": (_CT.lr, _T.lr),
    "batch_size": (_CT.batch_size, _T.batch_size),
    "seed": (_CT.seed, _T.seed),
    "threads": (_CT.threads, _T.threads),
    "hidden": (_C.hidden, _M.hidden),
    "dropout": (_C.dropout, _M.dropout),
    "version": ("2.2", "1"),
}


def _list_of(kind: Callable[[str], Any]) -> Callable[[str], list[Any]]:
    """An argparse `type`: comma-separated values, each parsed by `kind`."""

    def parse(text: str) -> list[Any]:
        return [kind(v) for v in text.split(",") if v.strip()]

    return parse


DROPOUT = checked(float, 0.0, 1.0, open_high=True)


def _default(dest: str) -> str:
    context, gcn = DEFAULTS[dest]
    return f"(default: {context}; gcn: {gcn})"


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add `ceci train`."""
    parser = add_command(
        subparsers,
        "train",
        help="train the CECI network and write a checkpoint and its model card",
        description=(
            "Train on the HM3D train scenes with early stopping on the validation scenes, and "
            "write a checkpoint at the best validation epoch plus its model card (<out>.json). "
            "v2 (the default) first trains --folds scene-fold models whose out-of-fold "
            "predictions fit the calibration. With --sweep-hidden/--sweep-dropout, train once "
            "per pair and write their validation losses instead. Runs under torchrun too."
        ),
        examples=EXAMPLE,
        func=run,
    )
    add_data_options(parser, cache=True)
    parser.add_argument(
        "--architecture",
        choices=ARCHITECTURES,
        default="context",
        help="context: v2 (distributions, success, rooms); gcn: the paper's v1 GCN "
        "(default: %(default)s)",
    )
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
    add = parser.add_argument
    add("--epochs", type=POSITIVE_INT, metavar="N", help=f"most epochs {_default('epochs')}")
    add(
        "--patience",
        type=POSITIVE_INT,
        metavar="N",
        help=f"stop after this many epochs without a lower validation loss {_default('patience')}",
    )
    add("--lr", type=POSITIVE_FLOAT, help=f"Adam(W) learning rate {_default('lr')}")
    add(
        "--batch-size",
        type=POSITIVE_INT,
        metavar="GRAPHS",
        help=f"graphs per optimizer step, over all processes {_default('batch_size')}",
    )
    add(
        "--seed",
        type=NON_NEGATIVE_INT,
        metavar="N",
        help=f"seed of the weights, dropout and batch order {_default('seed')}",
    )
    add("--threads", type=POSITIVE_INT, metavar="N", help=f"torch threads {_default('threads')}")
    add(
        "--hidden",
        type=POSITIVE_INT,
        metavar="N",
        help=f"width of every hidden layer {_default('hidden')}",
    )
    add(
        "--dropout",
        type=DROPOUT,
        metavar="P",
        help=f"dropout probability, in [0, 1) {_default('dropout')}",
    )
    add(
        "--layers",
        type=POSITIVE_INT,
        default=_M.layers,
        metavar="N",
        help="gcn: GCNConv layers (default: %(default)s)",
    )
    add(
        "--lr-decay",
        type=NON_NEGATIVE_FLOAT,
        default=_T.lr_decay,
        metavar="D",
        help="gcn: per optimizer step, lr_t = lr / (1 + D·t) (default: %(default)s)",
    )
    add(
        "--weight-decay",
        type=NON_NEGATIVE_FLOAT,
        default=_CT.weight_decay,
        metavar="W",
        help="context: AdamW weight decay (default: %(default)s)",
    )
    add(
        "--room-type-dropout",
        type=PROBABILITY,
        default=_CT.room_type_dropout,
        metavar="P",
        help="context: chance that a training room's type is hidden, per epoch "
        "(default: %(default)s)",
    )
    add(
        "--room-weight",
        type=NON_NEGATIVE_FLOAT,
        default=_CT.room_weight,
        metavar="W",
        help="context: weight of the room-level loss (default: %(default)s)",
    )
    add(
        "--folds",
        type=NON_NEGATIVE_INT,
        default=_CT.folds,
        metavar="K",
        help="context: scene folds for the calibration data; 0: no calibration "
        "(default: %(default)s)",
    )
    add(
        "--unknown",
        choices=UNKNOWN_MODES,
        default=_C.unknown,
        help="context: objects with no class are left out of every count (drop) or counted "
        "as one more class (input; builds the dataset with --keep-unresolved) "
        "(default: %(default)s)",
    )
    add(
        "--class-type-term",
        choices=("on", "off"),
        default="on",
        help="context: a learned success logit per (class, room type), added where a room has "
        "a type (default: %(default)s)",
    )
    add(
        "--composite-room-types",
        choices=("on", "off"),
        default="on",
        help="context: a composite room label ('Tie: Bedroom & Office', 'kitchen / dining "
        "room') is read as the mean of its types; off: as no type (default: %(default)s)",
    )
    add("--name", default="ceci-hm3d", help="model name in the checkpoint (default: %(default)s)")
    add("--version", default=None, help=f"model version in the checkpoint {_default('version')}")
    add(
        "--sweep-hidden",
        type=_list_of(POSITIVE_INT),
        default=None,
        metavar="N,N,...",
        help="sweep: hidden widths to try (default: no sweep)",
    )
    add(
        "--sweep-dropout",
        type=_list_of(DROPOUT),
        default=None,
        metavar="P,P,...",
        help="sweep: dropout probabilities to try (default: no sweep)",
    )
    add(
        "--sweep-out",
        type=Path,
        default=DEFAULT_SWEEP_OUT,
        metavar="JSON",
        help="sweep: where to write the validation losses (default: %(default)s)",
    )
    add("--quiet", action="store_true", help="no progress bars")


def _resolve_defaults(args: argparse.Namespace) -> None:
    """Fill the architecture-dependent flags left unset."""
    column = ARCHITECTURES.index(args.architecture)
    for dest, values in DEFAULTS.items():
        if getattr(args, dest) is None:
            setattr(args, dest, values[column])


def _configs(args: argparse.Namespace, taxonomy: Any, room_types: Any) -> tuple[Any, Any]:
    try:
        if args.architecture == "gcn":
            return (
                ModelConfig(
                    num_labels=len(taxonomy.input_labels),
                    num_outputs=taxonomy.num_outputs,
                    hidden=args.hidden,
                    layers=args.layers,
                    dropout=args.dropout,
                ),
                TrainConfig(
                    epochs=args.epochs,
                    lr=args.lr,
                    lr_decay=args.lr_decay,
                    batch_size=args.batch_size,
                    patience=args.patience,
                    seed=args.seed,
                    threads=args.threads,
                ),
            )
        return (
            ContextConfig(
                num_labels=len(taxonomy.input_labels),
                num_classes=len(taxonomy.classes),
                num_outputs=taxonomy.num_outputs,
                num_room_types=len(room_types),
                category_sizes=tuple(len(c.affordances) for c in taxonomy.categories.values()),
                hidden=args.hidden,
                dropout=args.dropout,
                unknown=args.unknown,
                class_type_term=args.class_type_term == "on",
                composite_room_types=args.composite_room_types == "on",
            ),
            ContextTrainConfig(
                epochs=args.epochs,
                lr=args.lr,
                weight_decay=args.weight_decay,
                batch_size=args.batch_size,
                patience=args.patience,
                seed=args.seed,
                threads=args.threads,
                room_type_dropout=args.room_type_dropout,
                room_weight=args.room_weight,
                folds=args.folds,
            ),
        )
    except ValueError as exc:
        raise CliError(str(exc)) from exc


def run(args: argparse.Namespace) -> int:
    # torch-heavy imports stay here so `ceci --help` and other commands start fast
    from model.taxonomy.room_types import load_room_types
    from model.taxonomy.taxonomy import load_taxonomy
    from model.training.distributed import DistributedError, Process

    _resolve_defaults(args)
    try:
        process = Process.from_env()
    except DistributedError as exc:
        raise CliError(str(exc)) from exc
    try:
        return _run(args, process, load_taxonomy(), load_room_types())
    finally:
        process.close()


def _run(args: argparse.Namespace, process: Any, taxonomy: Any, room_types: Any) -> int:
    from model.evaluation.model_card import card_path, write_model_card
    from model.nn.checkpoint import save_checkpoint
    from model.training.loop import TrainingError

    context = args.architecture == "context"
    if process.distributed and not context:
        raise CliError("--architecture gcn trains in one process only; run it without torchrun")
    sweeping = bool(args.sweep_hidden or args.sweep_dropout)
    outputs = [args.sweep_out] if sweeping else [args.out, card_path(args.out)]
    if process.is_main:
        check_outputs(outputs, force=args.force)
    model_config, train_config = _configs(args, taxonomy, room_types)
    if context and args.unknown == "input":
        args.keep_unresolved = True  # the dataset must hold the unresolved objects
    progress = not args.quiet and process.is_main
    ds = load_data(args, progress=progress)
    if context and args.unknown == "input" and not ds.summary.keep_unresolved:
        raise CliError(
            "--unknown input needs a dataset built with --keep-unresolved "
            "(`ceci dataset build --keep-unresolved`, or build from --data)"
        )
    if sweeping:
        rows = _sweep(args, ds, taxonomy, model_config, train_config, process, progress)
        if process.is_main:
            doc = {"train_config": asdict(train_config), "runs": rows}
            if not context:
                doc["layers"] = args.layers
            args.sweep_out.parent.mkdir(parents=True, exist_ok=True)
            args.sweep_out.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
            for r in rows:
                print(json.dumps(r))
            print(f"wrote {args.sweep_out}")
        return 0
    extra: dict[str, Any] = {}
    with input_errors(TrainingError):
        if context:
            from model.training.calibrated_run import train_calibrated

            result: Any = train_calibrated(
                ds.train, ds.val, taxonomy, model_config, train_config, process, progress
            )
            extra = {"room_types": room_types, "calibration": result.calibration_dict()}
        else:
            from model.training.gcn import train_gcn

            result = train_gcn(ds.train, ds.val, taxonomy, model_config, train_config, progress)
    if not process.is_main:
        return 0
    path = save_checkpoint(
        args.out,
        result.model,
        taxonomy,
        train_config=train_config,
        data_summary=ds.summary.to_dict(),
        val_metrics=result.val_metrics(),
        name=args.name,
        version=args.version,
        **extra,
    )
    card = write_model_card(path, taxonomy, card_path(path))
    if args.quiet:  # otherwise the progress bar closed with it
        print(result.stop_summary(), file=sys.stderr)
    summary = {k: v for k, v in result.val_metrics().items() if k != "folds"}
    print(json.dumps({**summary, "wall_s": round(result.wall_s, 1)}))
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB) and its model card {card}")
    return 0


def _sweep(
    args: argparse.Namespace,
    ds: Any,
    taxonomy: Any,
    model_config: Any,
    train_config: Any,
    process: Any,
    progress: bool,
) -> list[dict[str, float | int]]:
    from dataclasses import replace

    from model.training.loop import TrainingError, TrainResult, sweep

    def train_one(hidden: int, dropout: float) -> TrainResult[Any]:
        config = replace(model_config, hidden=hidden, dropout=dropout)
        if args.architecture == "gcn":
            from model.training.gcn import train_gcn

            return train_gcn(ds.train, ds.val, taxonomy, config, train_config, progress)
        from model.training.context import prepare, train_context

        items = prepare(ds.train, taxonomy, config, "train")
        val_items = prepare(ds.val, taxonomy, config, "val")
        return train_context(items, val_items, config, train_config, process, progress)

    with input_errors(TrainingError):
        return sweep(
            train_one, args.sweep_hidden or [args.hidden], args.sweep_dropout or [args.dropout]
        )
