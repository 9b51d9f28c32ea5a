"""`ceci dataset`: build the HM3D ground-truth dataset cache, or print a cache's counts."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from model.data.dataset import (
    SPLITS,
    DatasetConfig,
    DatasetError,
    DatasetSummary,
    build_dataset,
    load_dataset,
    save_dataset,
)
from model.paths import data_dir

DEFAULT_OUT = Path("artifacts") / "hm3d_dataset.npz"
_DEFAULTS = DatasetConfig()

BUILD_EXAMPLE = (
    "Example: ceci dataset build --hm3d ../shared/data --out artifacts/hm3d_dataset.npz "
    "--augment 10 --seed 0"
)
INFO_EXAMPLE = "Example: ceci dataset info artifacts/hm3d_dataset.npz"


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add `dataset build` and `dataset info`."""
    parser = subparsers.add_parser(
        "dataset",
        help="build or inspect the HM3D ground-truth dataset cache",
        description="Build or inspect the HM3D ground-truth dataset cache.",
        epilog=f"{BUILD_EXAMPLE}\n{INFO_EXAMPLE}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    actions = parser.add_subparsers(dest="dataset_command", required=True, metavar="ACTION")
    build = actions.add_parser(
        "build",
        help="build the dataset from the HM3DSem zip and write the cache",
        description=(
            "Read HM3DSem-v0.2.zip as distributed, build one ground-truth graph per scene, "
            "split scenes (HM3D train → train/val, HM3D val → test), add K augmented copies "
            "per train graph, write the cache and print its counts."
        ),
        epilog=BUILD_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    build.add_argument(
        "--hm3d",
        type=Path,
        default=None,
        metavar="PATH",
        help="data root holding hm3dsem/ (or hm3dsem/ itself, or the zip); "
        "default: $CECI_DATA_DIR, else ../shared/data",
    )
    build.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, metavar="PATH", help=f"default: {DEFAULT_OUT}"
    )
    build.add_argument(
        "--augment",
        type=int,
        default=_DEFAULTS.augmentations,
        metavar="K",
        help=f"augmented copies per train graph (default: {_DEFAULTS.augmentations})",
    )
    build.add_argument(
        "--seed", type=int, default=_DEFAULTS.seed, help=f"default: {_DEFAULTS.seed}"
    )
    build.add_argument(
        "--drop-fraction",
        type=float,
        default=_DEFAULTS.drop_fraction,
        help=f"share of all nodes deleted (objects only) per copy (default: "
        f"{_DEFAULTS.drop_fraction})",
    )
    build.add_argument(
        "--val-fraction",
        type=float,
        default=_DEFAULTS.val_fraction,
        help=f"share of HM3D train scenes used for validation (default: {_DEFAULTS.val_fraction})",
    )
    build.set_defaults(func=run_build)
    info = actions.add_parser(
        "info",
        help="print the counts of an existing cache",
        epilog=INFO_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    info.add_argument("path", type=Path, nargs="?", default=DEFAULT_OUT, metavar="PATH")
    info.set_defaults(func=run_info)


def run_build(args: argparse.Namespace) -> int:
    """Build, save and report; 1 on a data or configuration error, 2 when no data is found."""
    root = data_dir(args.hm3d)
    if root is None:
        print(
            "error: no HM3D data: pass --hm3d PATH or set CECI_DATA_DIR "
            "(expected PATH/hm3dsem/HM3DSem-v0.2.zip and PATH/hm3dsem/metadata.csv)",
            file=sys.stderr,
        )
        return 2
    start = time.perf_counter()
    try:
        config = DatasetConfig(
            augmentations=args.augment,
            drop_fraction=args.drop_fraction,
            val_fraction=args.val_fraction,
            seed=args.seed,
        )
        ds = build_dataset(root, config, progress=True)
        built = time.perf_counter() - start
        save_dataset(ds, args.out)
    except DatasetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    total = time.perf_counter() - start
    print(format_summary(ds.summary))
    print(f"build: {built:.1f} s; with writing {args.out}: {total:.1f} s")
    return 0


def run_info(args: argparse.Namespace) -> int:
    """Print the summary of a cache; 1 if it cannot be read."""
    try:
        ds = load_dataset(args.path)
    except DatasetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(format_summary(ds.summary))
    return 0


def format_summary(s: DatasetSummary) -> str:
    """The counts as an aligned plain-text table."""
    cats = list(s.labelled_nodes.get("train", {}))
    inst = s.instances
    lines = [
        f"HM3D instances: {inst['total']} total, {inst['mapped']} mapped to a class, "
        f"{inst['dropped']} dropped, {inst['unknown']} unknown to the mapping",
        f"augmentations K={s.augmentations}, drop fraction {s.drop_fraction}, "
        f"val fraction {s.val_fraction}, seed {s.seed}",
    ]
    if s.skipped_scenes:
        lines.append(
            f"skipped {len(s.skipped_scenes)} scene(s) with no train/val split in metadata.csv: "
            + ", ".join(s.skipped_scenes[:10])
        )
    header = ["split", "scenes", "graphs", "nodes", "objects"] + [f"gt:{c}" for c in cats]
    rows = [header]
    for split in SPLITS:
        rows.append(
            [
                split,
                str(s.scenes.get(split, 0)),
                str(s.graphs.get(split, 0)),
                str(s.nodes.get(split, 0)),
                str(s.object_nodes.get(split, 0)),
            ]
            + [f"{s.labelled_nodes[split][c]}/{s.category_nodes[split][c]}" for c in cats]
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines += ["  ".join(v.rjust(w) for v, w in zip(r, widths, strict=True)) for r in rows]
    lines.append("gt:<category> = object nodes with ground truth / object nodes in the category")
    return "\n".join(lines)
