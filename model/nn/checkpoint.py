"""Saving and loading CECI checkpoints: weights plus everything needed to rebuild and trust them.

A checkpoint is a plain dict written with `torch.save` and read back with
`torch.load(weights_only=True)`, so loading never runs pickled code. Its bytes depend only on
what it holds: no wall time, and the zip's folder name is fixed (torch would otherwise write the
file's name into it), so the same weights and metadata always give the same file and the same
`file_sha256`, the model's identity in `/readyz`, responses and the model card. `load_checkpoint_state`
checks a checkpoint and returns its weights as a state dict without importing the network
(nor torch_geometric), for serving; `load_checkpoint` also rebuilds the reference network,
for training and evaluation.

Two architectures: `gcn` (v1, the paper's GCN `CECINet`, `ModelConfig`: per-category
distributions only) and `context` (v2, `ContextNet`, `ContextConfig`: distributions, success
probabilities and room-level estimates; it also records the room-type vocabulary it reads and
its calibration). Format 1 files (written before v2) hold a `gcn` network and are still read.
"""

from __future__ import annotations

import hashlib
import io
import os
import pickle
import struct
import zipfile
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch
from torch import Tensor

from model.nn.config import ContextConfig, ContextTrainConfig, ModelConfig, TrainConfig
from model.taxonomy.room_types import RoomTypes
from model.taxonomy.taxonomy import Taxonomy

if TYPE_CHECKING:  # the network imports torch_geometric; only `load_checkpoint` needs it
    from model.nn.context import ContextNet
    from model.nn.network import CECINet

FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)
GCN, CONTEXT = "gcn", "context"
ARCHITECTURES = (GCN, CONTEXT)
# Keys every format holds; format 2 adds ARCHITECTURE_KEYS, and `context` ones CONTEXT_KEYS.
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
ARCHITECTURE_KEYS = ("architecture",)
CONTEXT_KEYS = ("room_types", "room_types_sha256", "calibration")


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


@dataclass(slots=True)
class CheckpointState:
    """A checked checkpoint with its weights as a state dict (no network built)."""

    state: dict[str, Tensor]  # the network's state_dict(): parameter/buffer name → tensor
    config: ModelConfig | ContextConfig  # ModelConfig for `gcn`, ContextConfig for `context`
    train_config: TrainConfig | ContextTrainConfig | None
    labels: list[str]
    taxonomy_sha256: str
    name: str
    version: str
    data_summary: dict[str, Any] = field(default_factory=dict)
    val_metrics: dict[str, Any] = field(default_factory=dict)
    architecture: str = GCN
    room_types: list[str] = field(default_factory=list)  # `context`: the room types it reads
    calibration: dict[str, Any] = field(default_factory=dict)  # `context`: what was fitted

    @property
    def is_context(self) -> bool:
        return self.architecture == CONTEXT


@dataclass(slots=True, kw_only=True)
class Checkpoint(CheckpointState):
    """A loaded checkpoint with its network rebuilt, in eval mode (training and evaluation)."""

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
    """Write a checkpoint (parent folders are created; the file is replaced atomically).

    A `ContextNet` needs the `room_types` it was trained with. The bytes are a function of the
    arguments alone: keep anything that varies between equal runs (wall time, host, paths) out
    of `data_summary`, `val_metrics` and `calibration`. Returns the path.
    """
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
        "labels": list(taxonomy.input_labels),
        "taxonomy_sha256": taxonomy.sha256,
        "data_summary": dict(data_summary or {}),
        "val_metrics": dict(val_metrics or {}),
        "name": name,
        "version": version,
    }
    if context:
        assert room_types is not None
        payload["room_types"] = list(room_types.names)
        payload["room_types_sha256"] = room_types.sha256
        payload["calibration"] = dict(calibration or {})
    p.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()  # a stream: the zip's folder is "archive/", not the file's name
    torch.save(payload, buffer)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")  # same folder: os.replace is atomic
    try:
        tmp.write_bytes(buffer.getbuffer())
        os.replace(tmp, p)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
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


def _metadata_dict(raw: Any, where: str) -> dict[str, Any]:
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise CheckpointError(f"{where}: expected a dict, got {type(raw).__name__}")
    return dict(raw)


def weight_problem(state: dict[str, Tensor]) -> str | None:
    """What makes a state dict unusable, naming the first tensor at fault, or None.

    Generic over the network: every floating-point tensor must be finite, and every batch-norm
    variance (`*running_var`) > 0 (the normalization divides by its square root).
    """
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


def load_checkpoint_state(
    path: str | Path, taxonomy: Taxonomy, room_types: RoomTypes | None = None
) -> CheckpointState:
    """Read and check a checkpoint, returning its weights as a state dict; builds no network.

    Raises CheckpointError when the file is missing or corrupt, keys are missing, the
    taxonomy hash or label vocabulary differs (for a v2 network: also the room types, when
    `room_types` is given), the config or weights are malformed, or a weight is not finite or
    a batch-norm variance not positive (`weight_problem`). (That the weights fit the config is
    checked by whoever builds a network from them.)
    """
    p = Path(path)
    where = f"checkpoint {str(p)!r}"
    if not p.is_file():
        raise CheckpointError(f"{where} not found (expected a .pt file)")
    try:
        raw = torch.load(p, map_location="cpu", weights_only=True)
    except _LOAD_ERRORS as exc:
        raise CheckpointError(
            f"{where} is corrupt or not a checkpoint: {type(exc).__name__}: {exc}"
        ) from exc
    if not isinstance(raw, dict):
        raise CheckpointError(f"{where}: expected a dict, got {type(raw).__name__}")
    missing = [k for k in REQUIRED_KEYS if k not in raw]
    if missing:
        raise CheckpointError(f"{where}: missing key(s) {missing}")
    version = raw["format_version"]
    if version not in READABLE_VERSIONS:
        raise CheckpointError(
            f"{where}: format_version {version!r}; this code reads {list(READABLE_VERSIONS)}"
        )
    architecture = GCN if version == 1 else raw.get("architecture")
    if architecture not in ARCHITECTURES:
        raise CheckpointError(
            f"{where}: architecture {architecture!r}; expected one of {list(ARCHITECTURES)}"
        )
    context = architecture == CONTEXT
    missing = [k for k in CONTEXT_KEYS if context and k not in raw]
    if missing:
        raise CheckpointError(f"{where}: missing key(s) {missing}")
    if raw["taxonomy_sha256"] != taxonomy.sha256:
        raise CheckpointError(
            f"{where} was trained for taxonomy {str(raw['taxonomy_sha256'])[:12]}…, "
            f"but the loaded taxonomy ({taxonomy.source}) is {taxonomy.sha256[:12]}…; "
            "retrain with `ceci train` or load the matching taxonomy"
        )
    labels = raw["labels"]
    if not isinstance(labels, list | tuple) or list(labels) != list(taxonomy.input_labels):
        raise CheckpointError(f"{where}: label vocabulary differs from the taxonomy")
    config_cls: type = ContextConfig if context else ModelConfig
    config = _dataclass_from(config_cls, raw["config"], f"{where} config")
    names: list[str] = []
    if context:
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
        if room_types is not None and names != list(room_types.names):
            raise CheckpointError(
                f"{where} was trained for room types {names}, but the loaded room-type "
                f"taxonomy ({room_types.source}) has {list(room_types.names)}; retrain with "
                "`ceci train` or load the matching room types"
            )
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
    bad = weight_problem(state)
    if bad is not None:
        raise CheckpointError(f"{where}: {bad}; the weights are unusable, retrain or restore them")
    return CheckpointState(
        state=state,  # as loaded (an OrderedDict keeps its `_metadata` for load_state_dict)
        config=config,
        train_config=train_config,
        labels=list(labels),
        taxonomy_sha256=str(raw["taxonomy_sha256"]),
        name=str(raw["name"]),
        version=str(raw["version"]),
        data_summary=_metadata_dict(raw["data_summary"], f"{where} data_summary"),
        val_metrics=_metadata_dict(raw["val_metrics"], f"{where} val_metrics"),
        architecture=architecture,
        room_types=names,
        calibration=_metadata_dict(raw.get("calibration"), f"{where} calibration"),
    )


def load_checkpoint(
    path: str | Path, taxonomy: Taxonomy, room_types: RoomTypes | None = None
) -> Checkpoint:
    """Read a checkpoint and rebuild its network, checking it against `taxonomy` (and, for a
    v2 network, `room_types` when given).

    Raises CheckpointError when the file is missing or corrupt, keys are missing, the
    taxonomy hash or label vocabulary differs, or the weights do not fit the config.
    """
    ckpt = load_checkpoint_state(path, taxonomy, room_types)
    model: CECINet | ContextNet
    if isinstance(ckpt.config, ContextConfig):
        from model.nn.context import ContextNet

        model = ContextNet(ckpt.config)
    else:
        from model.nn.network import CECINet  # imports torch_geometric: training, evaluation

        model = CECINet(ckpt.config)
    try:
        model.load_state_dict(ckpt.state)
    except (RuntimeError, TypeError, AttributeError) as exc:
        raise CheckpointError(
            f"checkpoint {str(Path(path))!r}: weights do not fit its config: {exc}"
        ) from exc
    model.eval()
    return Checkpoint(model=model, **{f.name: getattr(ckpt, f.name) for f in fields(ckpt)})
