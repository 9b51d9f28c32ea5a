"""Start-up: settings from the environment, and a clear failure when the checkpoint is unusable."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError

from model.nn.predictor import DEFAULT_CHECKPOINT
from service.api.app import StartupError, create_app
from service.api.config import Settings
from tests.service.support import REPO_ROOT, make_settings


def test_settings_defaults() -> None:
    s = Settings(_env_file=None)  # type: ignore[call-arg]
    if any(k.startswith("CECI_") for k in __import__("os").environ):
        pytest.skip("CECI_* variables are set in this environment")
    assert (s.host, s.port, s.model_path) == ("127.0.0.1", 8000, DEFAULT_CHECKPOINT)


def test_settings_read_ceci_env(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CECI_PORT", "9001")
    monkeypatch.setenv("CECI_MAX_NODES", "12")
    monkeypatch.setenv("CECI_LOG_LEVEL", "WARNING")
    monkeypatch.setenv("CECI_WORKERS", "2")
    s = Settings()
    assert (s.port, s.max_nodes, s.log_level, s.workers) == (9001, 12, "warning", 2)


def test_worker_app_reads_its_settings_when_called(monkeypatch: pytest.MonkeyPatch) -> None:
    """`ceci serve --workers N` hands uvicorn an import-string factory; each worker calls it."""
    from service.cli.serve import worker_app

    monkeypatch.setenv("CECI_MAX_NODES", "12")
    monkeypatch.setenv("CECI_MODEL_PATH", str(DEFAULT_CHECKPOINT))
    tiny = {"nodes": [{"id": f"n{i}", "layer": "room", "label": "room"} for i in range(13)]}
    # Host 127.0.0.1: the default Host policy of a loopback-bound service answers it
    with TestClient(worker_app(), base_url="http://127.0.0.1") as client:
        resp = client.post("/affordance", json={"graph": tiny})
    assert resp.status_code == 413
    assert "at most 12" in resp.json()["detail"][0]["msg"]


@pytest.mark.parametrize(
    ("field", "value"),
    [("port", 70000), ("max_nodes", 0), ("log_level", "loud"), ("workers", 0)],
)
def test_settings_reject_bad_values(field: str, value: object) -> None:
    with pytest.raises(ValidationError) as info:
        make_settings(**{field: value})
    assert info.value.errors()[0]["loc"] == (field,)


def test_missing_checkpoint_fails_startup_naming_the_path(tmp_path: Path) -> None:
    missing = tmp_path / "nope.pt"
    app = create_app(make_settings(model_path=missing))
    with pytest.raises(StartupError, match=r"nope\.pt"), TestClient(app):
        pass


@pytest.mark.parametrize("workers", ["1", "2"])
def test_corrupt_checkpoint_makes_ceci_serve_exit_nonzero(tmp_path: Path, workers: str) -> None:
    import os
    import subprocess

    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"this is not a checkpoint")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "service.cli.main",
            "serve",
            "--port",
            "0",
            "--model-path",
            str(bad),
        ],
        cwd=REPO_ROOT,
        env={**os.environ, "CECI_WORKERS": workers},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode != 0
    assert "corrupt.pt" in proc.stderr and "cannot load the model" in proc.stderr
    assert "start-up failed" in proc.stderr
