"""Helpers shared by the service tests (plain functions and constants; fixtures are in conftest)."""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from model.nn.predictor import DEFAULT_CHECKPOINT
from service.api.config import Settings
from service.api.middleware.request_log import JsonFormatter

REPO_ROOT = Path(__file__).resolve().parents[2]
EXAMPLE_GRAPH = REPO_ROOT / "examples" / "office_floor.json"
CHECKPOINT = DEFAULT_CHECKPOINT


def make_settings(**overrides: Any) -> Settings:
    """Settings with every field given, so the caller's CECI_* environment cannot leak in."""
    values: dict[str, Any] = {name: f.default for name, f in Settings.model_fields.items()}
    values.update(
        {
            "model_path": CHECKPOINT,
            "max_body_bytes": 1_000_000,
            "max_nodes": 1_000,
            "allowed_hosts": ["testserver", "127.0.0.1", "localhost"],  # TestClient's Host
        }
    )
    values.update(overrides)
    return Settings(**values)


class _JsonLines(logging.Handler):
    """Collects the JSON log lines a logger emits, decoded."""

    def __init__(self) -> None:
        super().__init__()
        self.lines: list[dict[str, Any]] = []
        self.setFormatter(JsonFormatter())

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(json.loads(self.format(record)))


@contextmanager
def captured_json_log(logger_name: str) -> Iterator[list[dict[str, Any]]]:
    """The decoded JSON lines logged to `logger_name` while the block runs."""
    handler = _JsonLines()
    logger = logging.getLogger(logger_name)
    logger.addHandler(handler)
    try:
        yield handler.lines
    finally:
        logger.removeHandler(handler)
