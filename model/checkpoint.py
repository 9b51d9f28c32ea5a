"""Saving and loading CECI checkpoints: weights plus everything needed to rebuild and trust them.

A checkpoint is a plain dict written with `torch.save` and read back with
`torch.load(weights_only=True)`, so loading never runs pickled code.
"""

from __future__ import annotations

import hashlib
import pickle
import zipfile
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import torch

from model.config import ModelConfig, TrainConfig
from model.network import CECINet
from model.taxonomy import Taxonomy

FORMAT_VERSION = 1
REQUIRED_KEYS = (
    "format_version",
    "model",
    "config",
    "train_config",
    "labels",
    "taxonomy_sha256",
    "data_summary",
    "val_metrics",
    "name",
    "version",
)


class CheckpointError(Exception):
    """A checkpoint is missing, unreadable, malformed or made for another taxonomy."""


@dataclass(slots=True)
class Checkpoint:
    """A loaded checkpoint. `model` is the rebuilt network in eval mode."""

    model: CECINet
    config: ModelConfig
    train_config: TrainConfig | None
    labels: list[str]
    taxonomy_sha256: str
    name: str
    version: str
    data_summary: dict[str, Any] = field(default_factory=dict)
    val_metrics: dict[str, Any] = field(default_factory=dict)


def save_checkpoint(
    path: str | Path,
    model: CECINet,
    taxonomy: Taxonomy,
    train_config: TrainConfig | None = None,
    data_summary: dict[str, Any] | None = None,
    val_metrics: dict[str, Any] | None = None,
    name: str = "ceci",
    version: str = "0",
) -> Path:
    """Write a checkpoint (parent folders are created). Returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    payload: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "model": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "config": asdict(model.config),
        "train_config": asdict(train_config) if train_config is not None else None,
        "labels": list(taxonomy.input_labels),
        "taxonomy_sha256": taxonomy.sha256,
        "data_summary": dict(data_summary or {}),
        "val_metrics": dict(val_metrics or {}),
        "name": name,
        "version": version,
    }
    torch.save(payload, p)
    return p


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _dataclass_from(cls: type, raw: Any, where: str) -> Any:
    if not isinstance(raw, dict):
        raise CheckpointError(f"{where}: expected a dict, got {type(raw).__name__}")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise CheckpointError(f"{where}: unknown field(s) {unknown}; accepted: {sorted(known)}")
    try:
        return cls(**raw)
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{where}: {exc}") from exc


def load_checkpoint(path: str | Path, taxonomy: Taxonomy) -> Checkpoint:
    """Read a checkpoint and rebuild its network, checking it against `taxonomy`.

    Raises CheckpointError when the file is missing or corrupt, keys are missing, the
    taxonomy hash or label vocabulary differs, or the weights do not fit the config.
    """
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"checkpoint {str(p)!r} not found (expected a .pt file)")
    try:
        raw = torch.load(p, map_location="cpu", weights_only=True)
    except (
        OSError,
        RuntimeError,
        EOFError,
        ValueError,
        pickle.UnpicklingError,
        zipfile.BadZipFile,
    ) as exc:
        raise CheckpointError(
            f"checkpoint {str(p)!r} is corrupt or not a checkpoint: {exc}"
        ) from exc
    if not isinstance(raw, dict):
        raise CheckpointError(f"checkpoint {str(p)!r}: expected a dict, got {type(raw).__name__}")
    missing = [k for k in REQUIRED_KEYS if k not in raw]
    if missing:
        raise CheckpointError(f"checkpoint {str(p)!r}: missing key(s) {missing}")
    if raw["format_version"] != FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {str(p)!r}: format_version {raw['format_version']!r}; "
            f"this code reads {FORMAT_VERSION}"
        )
    if raw["taxonomy_sha256"] != taxonomy.sha256:
        raise CheckpointError(
            f"checkpoint {str(p)!r} was trained for taxonomy {str(raw['taxonomy_sha256'])[:12]}…, "
            f"but the loaded taxonomy ({taxonomy.source}) is {taxonomy.sha256[:12]}…; "
            "retrain with `ceci train` or load the matching taxonomy"
        )
    if list(raw["labels"]) != list(taxonomy.input_labels):
        raise CheckpointError(f"checkpoint {str(p)!r}: label vocabulary differs from the taxonomy")
    config = _dataclass_from(ModelConfig, raw["config"], f"checkpoint {str(p)!r} config")
    if (
        config.num_labels != len(taxonomy.input_labels)
        or config.num_outputs != taxonomy.num_outputs
    ):
        raise CheckpointError(
            f"checkpoint {str(p)!r}: config has {config.num_labels} inputs / "
            f"{config.num_outputs} outputs; the taxonomy needs {len(taxonomy.input_labels)} / "
            f"{taxonomy.num_outputs}"
        )
    train_config = (
        _dataclass_from(TrainConfig, raw["train_config"], f"checkpoint {str(p)!r} train_config")
        if raw["train_config"] is not None
        else None
    )
    model = CECINet(config)
    try:
        model.load_state_dict(raw["model"])
    except (RuntimeError, TypeError, AttributeError) as exc:
        raise CheckpointError(
            f"checkpoint {str(p)!r}: weights do not fit its config: {exc}"
        ) from exc
    model.eval()
    return Checkpoint(
        model=model,
        config=config,
        train_config=train_config,
        labels=list(raw["labels"]),
        taxonomy_sha256=str(raw["taxonomy_sha256"]),
        name=str(raw["name"]),
        version=str(raw["version"]),
        data_summary=dict(raw["data_summary"] or {}),
        val_metrics=dict(raw["val_metrics"] or {}),
    )
