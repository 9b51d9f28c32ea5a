"""Paths: the shipped checkpoints, and where the licensed real data lives (a CLI flag,
`CECI_DATA_DIR`, or `../shared/data`)."""

from __future__ import annotations

import os
from pathlib import Path

ENV_VAR = "CECI_DATA_DIR"
REPO_ROOT = Path(__file__).resolve().parent.parent
WEIGHTS = Path(__file__).parent / "weights"  # package data, each checkpoint named by release
# The shipped checkpoint, the previous shipped model (v1, the paper's GCN) and the v2 release
# before the default (compared against in evaluation and the fetch missions).
DEFAULT_CHECKPOINT = WEIGHTS / "ceci_3.0.pt"
V1_CHECKPOINT = WEIGHTS / "ceci_1.pt"
V2_CHECKPOINT = WEIGHTS / "ceci_2.2.pt"


def last_checkpoint(evaluated: str | Path) -> Path | None:
    """The last shipped v2 (`V2_CHECKPOINT`) to compare `evaluated` with: None when the file
    is missing or is `evaluated` itself."""
    if not V2_CHECKPOINT.is_file() or V2_CHECKPOINT.resolve() == Path(evaluated).resolve():
        return None
    return V2_CHECKPOINT


def data_dir(explicit: str | Path | None = None) -> Path | None:
    """The data directory: `explicit`, else `$CECI_DATA_DIR`, else `../shared/data` if it exists."""
    if explicit is not None:
        return Path(explicit)
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env)
    for base in (Path.cwd(), REPO_ROOT):
        candidate = base.parent / "shared" / "data"
        if candidate.is_dir():
            return candidate
    return None


def hm3d_zip(root: Path) -> Path:
    return root / "hm3dsem" / "HM3DSem-v0.2.zip"


def hm3d_metadata(root: Path) -> Path:
    return root / "hm3dsem" / "metadata.csv"


def mp3d_example_house(root: Path) -> Path:
    return root / "mp3d" / "example_mp3d_scene.house"
