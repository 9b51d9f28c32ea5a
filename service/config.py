"""Service settings, read from `CECI_*` environment variables (`ceci serve` flags override them)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from model.predictor import DEFAULT_CHECKPOINT

LogLevel = Literal["critical", "error", "warning", "info", "debug"]


class Settings(BaseSettings):
    """Typed service configuration; every field maps to `CECI_<FIELD>` (e.g. `CECI_PORT`)."""

    model_config = SettingsConfigDict(env_prefix="CECI_", extra="ignore", frozen=True)

    # Interface to bind; 127.0.0.1 keeps the sidecar local to the robot's computer.
    host: str = "127.0.0.1"
    # TCP port (0 lets the OS pick one).
    port: int = Field(default=8000, ge=0, le=65535)
    # The CECI checkpoint loaded at start-up (default: the shipped model).
    model_path: Path = DEFAULT_CHECKPOINT
    # Requests with a larger body get 413 while the body streams in, before it is parsed.
    max_body_bytes: int = Field(default=8 * 1024 * 1024, ge=1)
    # Graphs with more nodes get 413 before validation and inference.
    max_nodes: int = Field(default=20_000, ge=1)
    # Level of the JSON log lines (and of uvicorn's own messages).
    log_level: LogLevel = "info"
    # torch intra-op threads for inference; None keeps torch's default (one per core).
    torch_threads: int | None = Field(default=None, ge=1)

    @field_validator("log_level", mode="before")
    @classmethod
    def _lower_log_level(cls, value: object) -> object:
        return value.lower() if isinstance(value, str) else value
