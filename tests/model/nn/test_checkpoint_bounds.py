"""Bounded start-up: a checkpoint's tensors are checked for shape, dtype and stored size before any
value is read (mapped, not loaded), so a tiny file cannot make the loader allocate gigabytes."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from model.nn.checkpoint import CheckpointError, load_checkpoint
from model.paths import DEFAULT_CHECKPOINT
from tests.service.support import REPO_ROOT

PEAK_RSS_GOAL_MB = 400

# Loads a checkpoint in a fresh interpreter; prints the refusal and the process's peak RSS
# (VmHWM: unlike ru_maxrss it starts afresh at exec, not at the forking test runner's peak).
_MEASURE = """
import json, sys
import torch
from model.nn.checkpoint import CheckpointError, load_checkpoint
from model.taxonomy.taxonomy import load_taxonomy

def peak_mb():
    with open("/proc/self/status") as f:
        return next(int(l.split()[1]) for l in f if l.startswith("VmHWM:")) / 1024

tax = load_taxonomy()
start = peak_mb()
try:
    load_checkpoint(sys.argv[1], tax)
    error = None
except CheckpointError as exc:
    error = str(exc)
print(json.dumps({"error": error, "peak_mb": peak_mb(), "start_mb": start}))
"""


def _tampered(tmp_path: Path, change: Callable[[dict[str, torch.Tensor], str], None]) -> Path:
    """The shipped checkpoint with `change(state, key)` applied to its first matrix."""
    raw = torch.load(DEFAULT_CHECKPOINT, map_location="cpu", weights_only=True)
    key = next(k for k, v in raw["model"].items() if v.dim() == 2)
    change(raw["model"], key)
    path = tmp_path / "tampered.pt"
    torch.save(raw, path)
    return path


def _measure(path: Path) -> dict[str, object]:
    proc = subprocess.run(
        [sys.executable, "-c", _MEASURE, str(path)],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    result: dict[str, object] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc (Linux)")
def test_an_expanded_tensor_is_refused_with_a_small_peak_rss(tmp_path: Path) -> None:
    def expand(state: dict[str, torch.Tensor], key: str) -> None:
        state[key] = torch.zeros(1).expand(16_000, 16_000)  # 1 GB as values, 4 bytes stored

    path = _tampered(tmp_path, expand)
    assert path.stat().st_size < 1_000_000
    result = _measure(path)
    assert result["error"] is not None and "(16000, 16000)" in str(result["error"])
    assert float(result["peak_mb"]) < PEAK_RSS_GOAL_MB, result  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        # the right shape, but one stored value repeated (stride 0)
        (lambda s, k: s.__setitem__(k, torch.zeros(1).expand(*s[k].shape)), "strides (0, 0)"),
        # the right shape, a view into a storage sixteen times its size
        (
            lambda s, k: s.__setitem__(
                k,
                torch.zeros(s[k].shape[0] * 4, s[k].shape[1] * 4)[: s[k].shape[0], : s[k].shape[1]],
            ),
            "contiguous bytes",
        ),
        # the right shape and size, another dtype
        (lambda s, k: s.__setitem__(k, s[k].double()), "dtype torch.float64"),
    ],
    ids=["expanded", "oversized-storage", "dtype"],
)
def test_tensors_must_be_plain_and_of_the_configured_dtype(
    tmp_path: Path, change: Callable[[dict[str, torch.Tensor], str], None], needle: str
) -> None:
    path = _tampered(tmp_path, change)
    with pytest.raises(CheckpointError, match="weights do not fit its config") as info:
        load_checkpoint(path)
    assert needle in str(info.value)


def test_the_shipped_checkpoint_still_loads() -> None:
    assert load_checkpoint(DEFAULT_CHECKPOINT).model is not None
