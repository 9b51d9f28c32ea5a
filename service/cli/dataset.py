"""`ceci dataset`: build the HM3D ground-truth dataset cache, or print a cache's counts."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from model.data.dataset import SPLITS, DatasetError, DatasetSummary, build_dataset
from model.data.dataset_cache import load_dataset, save_dataset
from service.cli.common import (
    add_alias,
    add_command,
    add_data_options,
    add_options,
    check_outputs,
    data_root,
    dataset_config,
    input_errors,
)

DEFAULT_OUT = Path("artifacts") / "hm3d_dataset.npz"

BUILD_EXAMPLE = (
    "Example: ceci dataset build --data ../shared/data --out artifacts/hm3d_dataset.npz "
    "--augment 10 --data-seed 0"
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
    build = add_command(
        actions,
        "build",
        help="build the dataset from the HM3DSem zip and write the cache",
        description="Build one ground-truth graph per HM3D scene, split the scenes (HM3D train "
        "→ train/val, val → test), add augmented copies, write the cache and print its counts.",
        examples=BUILD_EXAMPLE,
        func=run_build,
    )
    add_data_options(build, cache=False)
    add_alias(build, "--hm3d", "--data", type=Path, metavar="DIR")
    add_alias(build, "--seed", "--data-seed", type=int, metavar="N")
    add_options(build, ("--out", Path, DEFAULT_OUT, "NPZ", "the cache to write"))
    info = add_command(
        actions,
        "info",
        help="print the counts of an existing cache",
        description="Print the counts of a cache written by `ceci dataset build`.",
        examples=INFO_EXAMPLE,
        func=run_info,
    )
    help_path = "the cache (default: %(default)s)"
    info.add_argument(
        "path", type=Path, nargs="?", default=DEFAULT_OUT, metavar="NPZ", help=help_path
    )


def run_build(args: argparse.Namespace) -> int:
    root = data_root(args.data)
    check_outputs([args.out], force=None)
    start = time.perf_counter()
    with input_errors(DatasetError):
        ds = build_dataset(root, dataset_config(args), progress=True)
    built = time.perf_counter() - start
    save_dataset(ds, args.out)
    total = time.perf_counter() - start
    print(format_summary(ds.summary))
    print(f"build: {built:.1f} s; with writing {args.out}: {total:.1f} s")
    return 0


def run_info(args: argparse.Namespace) -> int:
    with input_errors(DatasetError):
        ds = load_dataset(args.path)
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
        f"heavy copies {s.heavy_augmentations}, val fraction {s.val_fraction}, seed {s.seed}"
        + (", unresolved objects kept as unknown" if s.keep_unresolved else ""),
    ]
    if s.skipped_scenes:
        lines.append(
            f"skipped {len(s.skipped_scenes)} scene(s) with no train/val split in metadata.csv: "
            + ", ".join(s.skipped_scenes[:10])
        )
    header = ["split", "scenes", "graphs", "nodes", "objects"] + [f"gt:{c}" for c in cats]
    rows = [header]
    for split in SPLITS:
        counts = [str(n.get(split, 0)) for n in (s.scenes, s.graphs, s.nodes, s.object_nodes)]
        gt = [f"{s.labelled_nodes[split][c]}/{s.category_nodes[split][c]}" for c in cats]
        rows.append([split, *counts, *gt])
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines += ["  ".join(v.rjust(w) for v, w in zip(r, widths, strict=True)) for r in rows]
    lines.append("gt:<category> = object nodes with ground truth / object nodes in the category")
    return "\n".join(lines)
