"""Saving and loading CECI checkpoints: weights plus everything needed to rebuild and trust them."""

from __future__ import annotations

import io
import pickle
import struct
import zipfile
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from model.files import file_sha256 as file_sha256  # re-exported: the one file hash
from model.files import write_atomic
from model.nn.config import ContextConfig, ContextTrainConfig, ModelConfig, TrainConfig
from model.nn.context import ContextNet
from model.nn.gcn import CECINet
from model.nn.trained_taxonomy import (
    Comparison,
    compare,
    taxonomy_record,
    trained_room_types,
    trained_taxonomy,
)
from model.taxonomy.room_types import RoomTypes, load_room_types
from model.taxonomy.taxonomy import Taxonomy, TaxonomyError, load_taxonomy, parse_taxonomy

FORMAT_VERSION = 3
GCN, CONTEXT = "gcn", "context"
ARCHITECTURES = (GCN, CONTEXT)
# Keys of every checkpoint; a `context` one adds CONTEXT_KEYS.
REQUIRED_KEYS = (
    "format_version",
    "architecture",
    "model",
    "config",
    "train_config",
    "taxonomy",
    "data_summary",
    "val_metrics",
    "name",
    "version",
)
CONTEXT_KEYS = ("room_types", "calibration")


# What `torch.load(weights_only=True)` raises on a damaged or foreign file: its restricted
# unpickler fails with UnpicklingError, but truncated or corrupted bytes also surface as the
# errors of the zip reader, `struct`, UTF-8 decoding, and the unpickler's own stack and memo
# (IndexError, KeyError, AssertionError...). Found by fuzzing saved checkpoints.
_LOAD_ERRORS: tuple[type[BaseException], ...] = (
    OSError,
    EOFError,
    RuntimeError,  # includes RecursionError and the zip reader's "PytorchStreamReader failed"
    ValueError,  # includes UnicodeDecodeError
    TypeError,
    LookupError,  # IndexError, KeyError
    AttributeError,
    AssertionError,
    ArithmeticError,  # OverflowError
    MemoryError,  # a corrupted size field
    struct.error,
    pickle.UnpicklingError,
    zipfile.BadZipFile,
)


class CheckpointError(Exception):
    """A checkpoint is missing, unreadable, malformed or made for another taxonomy."""


class TaxonomyMismatchError(CheckpointError):
    """The taxonomy (or room types) given contradicts the one the checkpoint was trained with;
    the message names every difference."""


@dataclass(slots=True)
class CheckpointState:
    """A checked checkpoint with its weights as a state dict (no network built)."""

    state: dict[str, Tensor]  # the network's state_dict(): parameter/buffer name → tensor
    config: ModelConfig | ContextConfig  # ModelConfig for `gcn`, ContextConfig for `context`
    train_config: TrainConfig | ContextTrainConfig | None
    taxonomy: Taxonomy  # the one it was trained with, with today's phrases
    name: str
    version: str
    data_summary: dict[str, Any] = field(default_factory=dict)
    val_metrics: dict[str, Any] = field(default_factory=dict)
    architecture: str = GCN
    room_types: list[str] = field(default_factory=list)  # `context`: the room types it reads
    room_vocabulary: RoomTypes | None = None  # `context`: those types, with today's synonyms
    calibration: dict[str, Any] = field(default_factory=dict)  # `context`: what was fitted
    notes: list[str] = field(default_factory=list)  # today's additions the model does not know

    @property
    def is_context(self) -> bool:
        return self.architecture == CONTEXT

    @property
    def labels(self) -> list[str]:
        """The input-label vocabulary (classes, structural labels, `unknown`)."""
        return list(self.taxonomy.input_labels)

    @property
    def taxonomy_sha256(self) -> str:
        return self.taxonomy.sha256


@dataclass(slots=True, kw_only=True)
class Checkpoint(CheckpointState):
    """A loaded checkpoint with its network rebuilt, in eval mode."""

    model: CECINet | ContextNet


def save_checkpoint(
    path: str | Path,
    model: CECINet | ContextNet,
    taxonomy: Taxonomy,
    train_config: TrainConfig | ContextTrainConfig | None = None,
    data_summary: dict[str, Any] | None = None,
    val_metrics: dict[str, Any] | None = None,
    name: str = "ceci",
    version: str = "0",
    *,
    room_types: RoomTypes | None = None,
    calibration: dict[str, Any] | None = None,
) -> Path:
    """Write a checkpoint (parent folders are created; the file is replaced atomically)."""
    p = Path(path)
    context = isinstance(model.config, ContextConfig)
    if context and room_types is None:
        raise CheckpointError("saving a v2 (context) network needs its room_types")
    payload: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "architecture": CONTEXT if context else GCN,
        "model": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "config": asdict(model.config),
        "train_config": asdict(train_config) if train_config is not None else None,
        "taxonomy": taxonomy_record(taxonomy),
        "data_summary": dict(data_summary or {}),
        "val_metrics": dict(val_metrics or {}),
        "name": name,
        "version": version,
    }
    if context:
        assert room_types is not None
        payload["room_types"] = list(room_types.names)
        payload["calibration"] = dict(calibration or {})
    p.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()  # a stream: the zip's folder is "archive/", not the file's name
    torch.save(payload, buffer)
    write_atomic(p, buffer.getvalue())  # OutputWriteError naming `p`; the old file stays
    return p


def stop_summary(best_epoch: int, epochs_run: int, max_epochs: int, patience: int) -> str:
    """How training ended: `early stop at epoch 27 (best 12, patience 15)`, or
    `ran all 60 epochs (best 41)`."""
    if epochs_run < max_epochs:
        return f"early stop at epoch {epochs_run} (best {best_epoch}, patience {patience})"
    return f"ran all {max_epochs} epochs (best {best_epoch})"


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


def _metadata_dict(raw: Any, where: str) -> dict[str, Any]:
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise CheckpointError(f"{where}: expected a dict, got {type(raw).__name__}")
    return dict(raw)


def weight_problem(state: dict[str, Tensor]) -> str | None:
    """What makes a state dict unusable, naming the first tensor at fault, or None."""
    for name, tensor in state.items():
        if not tensor.is_floating_point():
            continue  # e.g. num_batches_tracked
        values = tensor.detach()
        finite = torch.isfinite(values)
        if not bool(finite.all()):
            count = int((~finite).sum())
            return (
                f"tensor {name!r} {tuple(values.shape)} holds {count} non-finite value(s) "
                "(NaN or infinity)"
            )
        if name.endswith("running_var") and not bool((values > 0).all()):
            count = int((values <= 0).sum())
            return (
                f"batch-norm variance {name!r} {tuple(values.shape)} holds {count} value(s) "
                "<= 0 (a variance must be > 0)"
            )
    return None


def build_network(config: ModelConfig | ContextConfig) -> CECINet | ContextNet:
    """A fresh network for `config` (ContextConfig: ContextNet; ModelConfig: CECINet)."""
    return ContextNet(config) if isinstance(config, ContextConfig) else CECINet(config)


def fit_problems(state: dict[str, Tensor], net: nn.Module) -> list[str]:
    """Every tensor of `state` that does not fit `net`: missing, unexpected, misshapen, of
    another dtype, or not a plain tensor over exactly its own bytes (an expanded view, or a view
    into a larger storage). Reads shapes, strides and sizes only, never the values."""
    reference = net.state_dict()
    expected = {k: tuple(v.shape) for k, v in reference.items()}
    problems = [
        f"{k}: missing"
        for k in expected
        if k not in state and not k.endswith("num_batches_tracked")  # BatchNorm fills it in
    ]
    for k, v in state.items():
        if k not in expected:
            problems.append(f"{k}: unexpected key")
        elif tuple(v.shape) != expected[k]:
            problems.append(f"{k}: shape {tuple(v.shape)}, expected {expected[k]}")
        elif v.dtype != reference[k].dtype:
            problems.append(f"{k}: dtype {v.dtype}, expected {reference[k].dtype}")
        elif not v.is_contiguous() or v.untyped_storage().nbytes() != v.numel() * v.element_size():
            problems.append(
                f"{k}: stored as {v.untyped_storage().nbytes():,} bytes with strides "
                f"{tuple(v.stride())}, expected {v.numel() * v.element_size():,} contiguous bytes"
            )
    return problems


def _read(p: Path, where: str) -> tuple[dict[str, Any], str]:
    """The checkpoint's dict and architecture, with every required key."""
    if not p.is_file():
        raise CheckpointError(f"{where} not found (expected a .pt file)")
    try:  # mapped, not read: no tensor's bytes are touched before its shape and size pass
        raw = torch.load(p, map_location="cpu", weights_only=True, mmap=True)
    except _LOAD_ERRORS as exc:
        raise CheckpointError(
            f"{where} is corrupt or not a checkpoint: {type(exc).__name__}: {exc}"
        ) from exc
    if not isinstance(raw, dict):
        raise CheckpointError(f"{where}: expected a dict, got {type(raw).__name__}")
    version = raw.get("format_version")
    if version != FORMAT_VERSION:
        raise CheckpointError(
            f"{where}: format_version {version!r}; this code reads [{FORMAT_VERSION}]"
        )
    architecture = raw.get("architecture")
    required = [*REQUIRED_KEYS, *(CONTEXT_KEYS if architecture == CONTEXT else ())]
    missing = [k for k in required if k not in raw]
    if missing:
        raise CheckpointError(f"{where}: missing key(s) {missing}")
    if architecture not in ARCHITECTURES:
        raise CheckpointError(
            f"{where}: architecture {architecture!r}; expected one of {list(ARCHITECTURES)}"
        )
    return raw, str(architecture)


def _taxonomy(raw: dict[str, Any], where: str, reference: Taxonomy) -> tuple[Taxonomy, Comparison]:
    """The taxonomy the checkpoint was trained with, and how `reference` compares with it."""
    record = raw["taxonomy"]
    try:  # the record's shape and names
        parse_taxonomy(record, source=where)
    except (TaxonomyError, TypeError, AttributeError) as exc:
        raise CheckpointError(f"{where}: taxonomy: {exc}") from exc
    found = compare(record, reference)
    same = list(reference.classes) == record["classes"] and list(reference.categories) == list(
        record["categories"]
    )
    if found.conflicts or same:
        return reference, found
    return trained_taxonomy(record, reference, f"{where} (as trained)"), found


def _room_types(
    raw: dict[str, Any], config: ContextConfig, taxonomy: Taxonomy, reference: RoomTypes, where: str
) -> tuple[list[str], RoomTypes, list[str], tuple[str, ...]]:
    """A v2 checkpoint's room-type names, those types with today's synonyms, the conflicts with
    `reference` and the reference's types the model does not know."""
    names = raw["room_types"]
    if not isinstance(names, list | tuple) or not all(isinstance(n, str) for n in names):
        raise CheckpointError(f"{where}: room_types must be a list of names")
    names = list(names)
    if len(names) != config.num_room_types or config.num_classes != len(taxonomy.classes):
        raise CheckpointError(
            f"{where}: config reads {config.num_room_types} room types and "
            f"{config.num_classes} classes; the checkpoint lists {len(names)} room types "
            f"and the taxonomy has {len(taxonomy.classes)} classes"
        )
    if names == list(reference.names):
        return names, reference, [], ()
    vocabulary, conflicts, new = trained_room_types(names, reference, f"{where} (as trained)")
    return names, vocabulary, conflicts, new


def _check_config(config: ModelConfig | ContextConfig, taxonomy: Taxonomy, where: str) -> None:
    if (
        config.num_labels != len(taxonomy.input_labels)
        or config.num_outputs != taxonomy.num_outputs
    ):
        raise CheckpointError(
            f"{where}: config has {config.num_labels} inputs / "
            f"{config.num_outputs} outputs; the taxonomy needs {len(taxonomy.input_labels)} / "
            f"{taxonomy.num_outputs}"
        )
    sizes = tuple(len(c.affordances) for c in taxonomy.categories.values())
    if isinstance(config, ContextConfig) and config.category_sizes != sizes:
        raise CheckpointError(
            f"{where}: config has categories of {list(config.category_sizes)} affordances; "
            f"the taxonomy has {list(sizes)}"
        )


def load_checkpoint_state(
    path: str | Path, taxonomy: Taxonomy | None = None, room_types: RoomTypes | None = None
) -> CheckpointState:
    """Read and check a checkpoint, returning its weights as a state dict. `taxonomy` and
    `room_types` may add to what it was trained with, not contradict it (TaxonomyMismatchError).
    Raises CheckpointError when it is missing, corrupt, malformed or has a bad weight."""
    p = Path(path)
    where = f"checkpoint {str(p)!r}"
    raw, architecture = _read(p, where)
    reference = taxonomy if taxonomy is not None else load_taxonomy()
    served, found = _taxonomy(raw, where, reference)
    context = architecture == CONTEXT
    config_cls: type = ContextConfig if context else ModelConfig
    config = _dataclass_from(config_cls, raw["config"], f"{where} config")
    names: list[str] = []
    vocabulary, conflicts = None, list(found.conflicts)
    new_types: tuple[str, ...] = ()
    sources = [reference.source]
    if context:
        types = room_types if room_types is not None else load_room_types()
        names, vocabulary, more, new_types = _room_types(raw, config, served, types, where)
        conflicts += more
        sources.append(types.source)
    if conflicts:
        raise TaxonomyMismatchError(
            f"{where} was trained with a taxonomy that {' and '.join(sources)} contradict: "
            + "; ".join(conflicts)
            + ". Load the taxonomy it was trained with, or retrain with `ceci train`"
        )
    _check_config(config, served, where)
    train_cls: type = ContextTrainConfig if context else TrainConfig
    train_config = (
        _dataclass_from(train_cls, raw["train_config"], f"{where} train_config")
        if raw["train_config"] is not None
        else None
    )
    state = raw["model"]
    if not isinstance(state, dict) or not all(
        isinstance(k, str) and isinstance(v, Tensor) for k, v in state.items()
    ):
        raise CheckpointError(
            f"{where}: weights do not fit its config: 'model' must map parameter names to "
            f"tensors, got {type(state).__name__}"
        )
    problems = fit_problems(state, build_network(config))
    if problems:
        raise CheckpointError(
            f"{where}: weights do not fit its config {config}: " + "; ".join(problems[:20])
        )
    bad = weight_problem(state)
    if bad is not None:
        raise CheckpointError(f"{where}: {bad}; the weights are unusable, retrain or restore them")
    name, model_version = str(raw["name"]), str(raw["version"])
    additions = Comparison([], found.new_categories, found.new_classes, new_types)
    return CheckpointState(
        state=state,  # as loaded (an OrderedDict keeps its `_metadata` for load_state_dict)
        config=config,
        train_config=train_config,
        taxonomy=served,
        name=name,
        version=model_version,
        data_summary=_metadata_dict(raw["data_summary"], f"{where} data_summary"),
        val_metrics=_metadata_dict(raw["val_metrics"], f"{where} val_metrics"),
        architecture=architecture,
        room_types=names,
        room_vocabulary=vocabulary,
        calibration=_metadata_dict(raw.get("calibration"), f"{where} calibration"),
        notes=additions.notes(f"{name} {model_version}"),
    )


def load_checkpoint(
    path: str | Path, taxonomy: Taxonomy | None = None, room_types: RoomTypes | None = None
) -> Checkpoint:
    """`load_checkpoint_state`, with its network rebuilt in eval mode."""
    ckpt = load_checkpoint_state(path, taxonomy, room_types)
    model = build_network(ckpt.config)
    try:
        model.load_state_dict(ckpt.state)
    except (RuntimeError, TypeError, AttributeError) as exc:
        raise CheckpointError(
            f"checkpoint {str(Path(path))!r}: weights do not fit its config: {exc}"
        ) from exc
    model.eval()
    return Checkpoint(model=model, **{f.name: getattr(ckpt, f.name) for f in fields(ckpt)})
