"""`ceci train`: train the CECI network on the HM3D dataset and write a checkpoint."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

from model.data.dataset import DatasetConfig, DatasetError, HM3DDataset, build_dataset, load_dataset
from model.nn.config import ModelConfig, TrainConfig
from model.paths import data_dir
from model.taxonomy.taxonomy import load_taxonomy

EXAMPLE = "Example: ceci train --data ../shared/data --out model/weights/ceci_default.pt"
SWEEP_EXAMPLE = (
    "Example: ceci train --data ../shared/data --sweep-hidden 32,64,128 "
    "--sweep-dropout 0,0.1,0.3 --sweep-out reports/sweep.json --epochs 60"
)
_M, _T, _D = ModelConfig(), TrainConfig(), DatasetConfig()


def _ints(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v.strip()]


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v.strip()]


def add_data_arguments(parser: argparse.ArgumentParser) -> None:
    """--data / --dataset / --augment / --data-seed, shared by `train` and `evaluate`."""
    parser.add_argument(
        "--data",
        type=Path,
        default=None,
        metavar="DIR",
        help="data root holding hm3dsem/ (default: $CECI_DATA_DIR, else ../shared/data)",
    )
    parser.add_argument(
        "--dataset",
        type=Path,
        default=None,
        metavar="PATH",
        help="a cache from `ceci dataset build`; used instead of building from --data",
    )
    parser.add_argument(
        "--augment",
        type=int,
        default=_D.augmentations,
        metavar="K",
        help=f"augmented copies per train graph when building (default: {_D.augmentations})",
    )
    parser.add_argument(
        "--data-seed",
        type=int,
        default=_D.seed,
        help=f"seed of the train/val split and augmentation (default: {_D.seed})",
    )


def load_data(args: argparse.Namespace) -> HM3DDataset:
    """The dataset from --dataset if given, else built from --data. Raises DatasetError."""
    if args.dataset is not None:
        return load_dataset(args.dataset, load_taxonomy())
    root = data_dir(args.data)
    if root is None:
        raise DatasetError("no data directory: pass --data DIR or set CECI_DATA_DIR")
    config = DatasetConfig(augmentations=args.augment, seed=args.data_seed)
    return build_dataset(root, config, progress=not args.quiet)


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add `ceci train`."""
    parser = subparsers.add_parser(
        "train",
        help="train the CECI network and write a checkpoint",
        description=(
            "Train the 9-layer GCN on the HM3D train scenes with early stopping on the "
            "validation scenes, and write a checkpoint at the best validation epoch. With "
            "--sweep-hidden/--sweep-dropout, train once per pair and write their validation "
            "losses instead."
        ),
        epilog=f"{EXAMPLE}\n{SWEEP_EXAMPLE}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_data_arguments(parser)
    parser.add_argument("--out", type=Path, default=Path("artifacts") / "ceci.pt", metavar="PATH")
    parser.add_argument("--epochs", type=int, default=_T.epochs, help=f"default: {_T.epochs}")
    parser.add_argument("--patience", type=int, default=_T.patience, help=f"default: {_T.patience}")
    parser.add_argument("--lr", type=float, default=_T.lr, help=f"default: {_T.lr}")
    parser.add_argument(
        "--lr-decay",
        type=float,
        default=_T.lr_decay,
        help=f"per-step decay, lr/(1+decay*step) (default: {_T.lr_decay})",
    )
    parser.add_argument(
        "--batch-size", type=int, default=_T.batch_size, help=f"graphs (default: {_T.batch_size})"
    )
    parser.add_argument("--seed", type=int, default=_T.seed, help=f"default: {_T.seed}")
    parser.add_argument("--threads", type=int, default=_T.threads, help=f"default: {_T.threads}")
    parser.add_argument("--hidden", type=int, default=_M.hidden, help=f"default: {_M.hidden}")
    parser.add_argument("--layers", type=int, default=_M.layers, help=f"default: {_M.layers}")
    parser.add_argument("--dropout", type=float, default=_M.dropout, help=f"default: {_M.dropout}")
    parser.add_argument("--name", default="ceci-hm3d", help="checkpoint name (default: ceci-hm3d)")
    parser.add_argument("--version", default="1", help="checkpoint version (default: 1)")
    parser.add_argument("--sweep-hidden", type=_ints, default=None, metavar="N,N,...")
    parser.add_argument("--sweep-dropout", type=_floats, default=None, metavar="P,P,...")
    parser.add_argument(
        "--sweep-out", type=Path, default=Path("reports") / "sweep.json", metavar="PATH"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # torch-heavy imports stay here so `ceci --help` and other commands start fast
    from model.nn.checkpoint import save_checkpoint
    from model.training.train import TrainingError, sweep, train

    try:
        taxonomy = load_taxonomy()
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
        ds = load_data(args)
        if args.sweep_hidden or args.sweep_dropout:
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
            args.sweep_out.parent.mkdir(parents=True, exist_ok=True)
            doc = {"train_config": asdict(train_config), "layers": args.layers, "runs": rows}
            args.sweep_out.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
            for r in rows:
                print(json.dumps(r))
            print(f"wrote {args.sweep_out}")
            return 0
        result = train(
            ds.train, ds.val, taxonomy, model_config, train_config, progress=not args.quiet
        )
    except (DatasetError, TrainingError, ValueError) as exc:
        print(f"ceci train: error: {exc}", file=sys.stderr)
        return 2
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
    print(json.dumps(result.val_metrics()))
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
    return 0
