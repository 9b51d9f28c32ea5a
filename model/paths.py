"""Where the licensed real data lives: a CLI flag, `CECI_DATA_DIR`, or `../shared/data`."""

from __future__ import annotations

import os
from pathlib import Path

ENV_VAR = "CECI_DATA_DIR"
REPO_ROOT = Path(__file__).resolve().parent.parent
# The shipped checkpoint (package data), the previous shipped model (v1, the paper's GCN) and
# the last shipped v2 (2.1, compared against in evaluation and the fetch missions).
DEFAULT_CHECKPOINT = Path(__file__).parent / "weights" / "ceci_default.pt"
V1_CHECKPOINT = Path(__file__).parent / "weights" / "ceci_v1.pt"
V2_CHECKPOINT = Path(__file__).parent / "weights" / "ceci_v2.pt"


def last_checkpoint(evaluated: str | Path) -> Path | None:
    """The last shipped v2 (`V2_CHECKPOINT`) to compare `evaluated` with: None when the file
    is missing or is `evaluated` itself."""
    if not V2_CHECKPOINT.is_file() or V2_CHECKPOINT.resolve() == Path(evaluated).resolve():
        return None
    return V2_CHECKPOINT


def data_dir(explicit: str | Path | None = None) -> Path | None:
    """The data directory: `explicit`, else `$CECI_DATA_DIR`, else `../shared/data` if it exists.

    Returns None when nothing is configured and the default does not exist.
    """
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


def mp3d_category_mapping(root: Path) -> Path:
    return root / "matterport3d" / "category_mapping.tsv"


def mp3d_example_house(root: Path) -> Path:
    return root / "mp3d" / "example_mp3d_scene.house"
