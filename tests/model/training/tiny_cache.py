"""A tiny dataset cache (`ceci dataset build` format) of the fixture scenes, for CLI runs of
`ceci train` and `ceci evaluate` without real data."""

from __future__ import annotations

from pathlib import Path

from model.data.dataset import DatasetConfig, HM3DDataset, summarize
from model.data.dataset_cache import save_dataset
from tests.model import tiny_scenes as fx


def write_tiny_cache(path: Path, train: int = 16) -> Path:
    """`train` train, 4 val and 4 test scenes, with a dataset summary like a real build's."""
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    splits = {
        "train": fx.graphs(train, 1, tax, mapping),
        "val": fx.graphs(4, 2, tax, mapping),
        "test": fx.graphs(4, 3, tax, mapping),
    }
    summary = summarize(
        splits,
        scenes={k: len(v) for k, v in splits.items()},
        taxonomy=tax,
        config=DatasetConfig(augmentations=0),
        provenance={
            "source_sha256": "0" * 64,
            "metadata_sha256": "0" * 64,
            "taxonomy_sha256": tax.sha256,
            "raw_mapping_sha256": "0" * 64,
        },
        instances={"total": 0, "mapped": 0, "dropped": 0, "unknown": 0},
        skipped_scenes=[],
    )
    save_dataset(HM3DDataset(splits["train"], splits["val"], splits["test"], summary), path)
    return path
