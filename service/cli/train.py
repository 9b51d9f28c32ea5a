"""`ceci train`: train the CECI network (v2 `context`, or the paper's v1 `gcn`) on HM3D and write
a checkpoint and its model card. v2 also trains under `torchrun`; rank 0 writes the outputs.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import asdict, fields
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
    FRACTION,
    NON_NEGATIVE_FLOAT,
    NON_NEGATIVE_INT,
    POSITIVE_FLOAT,
    POSITIVE_INT,
    PROBABILITY,
    CliError,
    add_command,
    add_data_options,
    add_options,
    check_outputs,
    input_errors,
    load_data,
)

DEFAULT_OUT = Path("runs") / "ceci.pt"
DEFAULT_SWEEP_OUT = Path("runs") / "sweep.json"
ARCHITECTURES = ("context", "gcn")
EXAMPLE = """\
Examples:
  ceci train --data ../shared/data --out runs/ceci.pt --name ceci-hm3d --version 3.0
  torchrun --standalone --nproc-per-node 2 -m service.cli.main train --dataset \\
      artifacts/hm3d_dataset.npz --out runs/ceci.pt
  ceci train --architecture gcn --out runs/ceci_1.pt --version 1
  ceci train --data ../shared/data --sweep-hidden 32,64,128 --sweep-dropout 0,0.3,0.5 \\
      --sweep-out runs/sweep.json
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
    "version": ("3.0", "1"),
}


def _list_of(kind: Callable[[str], Any]) -> Callable[[str], list[Any]]:
    """An argparse `type`: comma-separated values, each parsed by `kind`."""
    return lambda text: [kind(v) for v in text.split(",") if v.strip()]


DROPOUT = FRACTION
# Architecture-dependent flags: (flag, type, metavar, help); defaults in DEFAULTS.
ARCHITECTURE_FLAGS = (
    ("--epochs", POSITIVE_INT, "N", "most epochs"),
    ("--patience", POSITIVE_INT, "N", "stop after N epochs without a lower validation loss"),
    ("--lr", POSITIVE_FLOAT, None, "Adam(W) learning rate"),
    ("--batch-size", POSITIVE_INT, "GRAPHS", "graphs per optimizer step, over all processes"),
    ("--seed", NON_NEGATIVE_INT, "N", "seed of the weights, dropout and batch order"),
    ("--threads", POSITIVE_INT, "N", "torch threads"),
    ("--hidden", POSITIVE_INT, "N", "width of every hidden layer"),
    ("--dropout", DROPOUT, "P", "dropout probability, in [0, 1)"),
)


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add `ceci train`."""
    parser = add_command(
        subparsers,
        "train",
        help="train the CECI network and write a checkpoint and its model card",
        description=(
            "Train on the HM3D train scenes with early stopping on the validation scenes; write "
            "the checkpoint of the best validation epoch and its model card (<out>.json). With "
            "--sweep-hidden/--sweep-dropout, write each pair's validation loss instead."
        ),
        examples=EXAMPLE,
        func=run,
    )
    add_data_options(parser, cache=True)
    add = parser.add_argument
    add(
        "--architecture",
        choices=ARCHITECTURES,
        default="context",
        help="context: v2; gcn: the paper's v1 GCN (default: %(default)s)",
    )
    help_out = "the checkpoint; its card goes to <out>.json (default: %(default)s)"
    add("--out", type=Path, default=DEFAULT_OUT, metavar="PT", help=help_out)
    add("--force", action="store_true", help="overwrite --out even if git tracks it")
    for flag, kind, metavar, text in ARCHITECTURE_FLAGS:
        context, gcn = DEFAULTS[flag[2:].replace("-", "_")]
        add(flag, type=kind, metavar=metavar, help=f"{text} (default: {context}; gcn: {gcn})")
    add_options(
        parser,
        ("--layers", POSITIVE_INT, _M.layers, "N", "gcn: GCNConv layers"),
        ("--lr-decay", NON_NEGATIVE_FLOAT, _T.lr_decay, "D", "gcn: lr_t = lr / (1 + D·t)"),
        ("--weight-decay", NON_NEGATIVE_FLOAT, _CT.weight_decay, "W", "context: AdamW decay"),
        ("--room-type-dropout", PROBABILITY, _CT.room_type_dropout, "P", "context: type hidden"),
        ("--room-weight", NON_NEGATIVE_FLOAT, _CT.room_weight, "W", "context: room-loss weight"),
        ("--folds", NON_NEGATIVE_INT, _CT.folds, "K", "context: calibration folds; 0: none"),
    )
    add(
        "--unknown",
        choices=UNKNOWN_MODES,
        default=_C.unknown,
        help="context: objects with no class are left out (drop) or one more class (input) "
        "(default: %(default)s)",
    )
    on_off: dict[str, Any] = {"choices": ("on", "off"), "default": "on"}
    help_term = "context: a success logit per (class, room type) (default: %(default)s)"
    add("--class-type-term", **on_off, help=help_term)
    help_composite = "context: a composite room label is its types' mean (default: %(default)s)"
    add("--composite-room-types", **on_off, help=help_composite)
    help_evidence = (
        "context: other objects' known outcomes (named sub-categories, inspections) are input, "
        "trained by revealing a random share of each graph's labelled objects (default: %(default)s)"
    )
    add("--evidence", **on_off, help=help_evidence)
    add(
        "--reveal-none",
        type=PROBABILITY,
        default=_CT.reveal_none,
        metavar="P",
        help="context with --evidence: chance a graph copy reveals nothing in an epoch "
        "(default: %(default)s)",
    )
    add("--name", default="ceci-hm3d", help="model name in the checkpoint (default: %(default)s)")
    context, gcn = DEFAULTS["version"]
    add("--version", help=f"model version in the checkpoint (default: {context}; gcn: {gcn})")
    for flag, kind, metavar, text in (
        ("--sweep-hidden", POSITIVE_INT, "N,N,...", "hidden widths"),
        ("--sweep-dropout", DROPOUT, "P,P,...", "dropout probabilities"),
    ):
        add(flag, type=_list_of(kind), metavar=metavar, help=f"sweep: {text} (default: no sweep)")
    help_sweep = "sweep: where to write the validation losses (default: %(default)s)"
    add("--sweep-out", type=Path, default=DEFAULT_SWEEP_OUT, metavar="JSON", help=help_sweep)
    add("--quiet", action="store_true", help="no progress bars")


def _resolve_defaults(args: argparse.Namespace) -> None:
    """Fill the architecture-dependent flags left unset."""
    column = ARCHITECTURES.index(args.architecture)
    for dest, values in DEFAULTS.items():
        if getattr(args, dest) is None:
            setattr(args, dest, values[column])


def _from_args(cls: Any, args: argparse.Namespace, **fixed: Any) -> Any:
    """`cls` with each field of the same name taken from `args`, then `fixed`."""
    names = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in vars(args).items() if k in names} | fixed)


def _configs(args: argparse.Namespace, taxonomy: Any, room_types: Any) -> tuple[Any, Any]:
    sizes = {"num_labels": len(taxonomy.input_labels), "num_outputs": taxonomy.num_outputs}
    try:
        if args.architecture == "gcn":
            return _from_args(ModelConfig, args, **sizes), _from_args(TrainConfig, args)
        model = _from_args(
            ContextConfig,
            args,
            **sizes,
            num_classes=len(taxonomy.classes),
            num_room_types=len(room_types),
            category_sizes=tuple(len(c.affordances) for c in taxonomy.categories.values()),
            class_type_term=args.class_type_term == "on",
            composite_room_types=args.composite_room_types == "on",
            evidence=args.evidence == "on",
        )
        return model, _from_args(ContextTrainConfig, args)
    except ValueError as exc:
        raise CliError(str(exc)) from exc


def run(args: argparse.Namespace) -> int:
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
    from model.files import write_atomic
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
            write_atomic(args.sweep_out, json.dumps(doc, indent=2) + "\n")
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
