"""Weights are checked where checkpoints load: a non-finite value or a batch-norm variance that
is not positive makes the checkpoint unusable (CheckpointError naming the tensor), for either
loader and for the service (`ceci serve` exits 2)."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from model.nn.checkpoint import (
    CheckpointError,
    load_checkpoint,
    load_checkpoint_state,
    weight_problem,
)
from model.paths import DEFAULT_CHECKPOINT, REPO_ROOT, V1_CHECKPOINT
from model.taxonomy.taxonomy import load_taxonomy

TAX = load_taxonomy()
BN_VAR = "norms.0.running_var"


def damaged(
    tmp_path: Path, name: str, change: Callable[[torch.Tensor], None], source: Path
) -> Path:
    """A shipped checkpoint (`source`) with one tensor changed in place."""
    raw = torch.load(source, map_location="cpu", weights_only=True)
    change(raw["model"][name])
    path = tmp_path / "damaged.pt"
    torch.save(raw, path)
    return path


def one_nan(t: torch.Tensor) -> None:
    t.view(-1)[3] = float("nan")


def all_inf(t: torch.Tensor) -> None:
    t.fill_(float("inf"))


def negative(t: torch.Tensor) -> None:
    t.view(-1)[0] = -0.5


def zero(t: torch.Tensor) -> None:
    t.view(-1)[1] = 0.0


CASES = [  # v2 (the default) and v1 (the GCN with batch normalization)
    (DEFAULT_CHECKPOINT, "object_hidden.weight", one_nan, "non-finite"),
    (DEFAULT_CHECKPOINT, "room_head.bias", all_inf, "non-finite"),
    (DEFAULT_CHECKPOINT, "success_scale", one_nan, "non-finite"),
    (V1_CHECKPOINT, "convs.2.lin.weight", one_nan, "non-finite"),
    (V1_CHECKPOINT, "convs.0.bias", all_inf, "non-finite"),
    (V1_CHECKPOINT, BN_VAR, negative, "<= 0"),
    (V1_CHECKPOINT, BN_VAR, zero, "<= 0"),
    (V1_CHECKPOINT, "norms.1.running_mean", one_nan, "non-finite"),
]


@pytest.mark.parametrize("loader", [load_checkpoint, load_checkpoint_state])
@pytest.mark.parametrize(("source", "name", "change", "says"), CASES)
def test_bad_weights_are_refused_naming_the_tensor(
    tmp_path: Path,
    loader: Callable[..., object],
    source: Path,
    name: str,
    change: Callable,
    says: str,
) -> None:
    path = damaged(tmp_path, name, change, source)
    with pytest.raises(CheckpointError, match=says) as info:
        loader(path, TAX)
    assert repr(name) in str(info.value) and "damaged.pt" in str(info.value)


def test_the_check_is_generic_over_the_state_dict() -> None:
    assert weight_problem({"any.weight": torch.ones(3), "steps": torch.tensor(7)}) is None
    assert "'x.running_var'" in str(weight_problem({"x.running_var": torch.zeros(2)}))
    bad = weight_problem({"half": torch.tensor([1.0, float("-inf")], dtype=torch.float16)})
    assert bad is not None and "'half'" in bad and "1 non-finite" in bad


@pytest.mark.parametrize("source", [DEFAULT_CHECKPOINT, V1_CHECKPOINT])
def test_the_shipped_checkpoints_pass(source: Path) -> None:
    raw = torch.load(source, map_location="cpu", weights_only=True)
    assert weight_problem(raw["model"]) is None


def test_ceci_serve_refuses_to_start_on_a_nan_weight(tmp_path: Path) -> None:
    path = damaged(tmp_path, "object_hidden.weight", one_nan, DEFAULT_CHECKPOINT)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "service.cli.main",
            "serve",
            "--port",
            "0",
            "--model-path",
            str(path),
        ],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "'object_hidden.weight'" in proc.stderr and "non-finite" in proc.stderr
    assert "Uvicorn running" not in proc.stderr and "Traceback" not in proc.stderr
