"""Service settings, read from `CECI_*` environment variables (`ceci serve` flags override them)."""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from model.paths import DEFAULT_CHECKPOINT, REPO_ROOT
from service.api.faults import parse_faults

LogLevel = Literal["critical", "error", "warning", "info", "debug"]
LOOPBACK_HOSTS = ("localhost", "127.0.0.1", "[::1]")  # as Host carries them (IPv6 in brackets)


def is_loopback(host: str) -> bool:
    """Whether an interface to bind (`CECI_HOST`) is a loopback one: `localhost` or a loopback
    address (127.0.0.0/8, ::1); not a name or `0.0.0.0`."""
    if host.strip().lower() in ("localhost", "localhost."):
        return True
    try:
        return ipaddress.ip_address(host.strip().strip("[]")).is_loopback
    except ValueError:
        return False


class Settings(BaseSettings):
    """Typed service configuration; every field maps to `CECI_<FIELD>` (e.g. `CECI_PORT`)."""

    model_config = SettingsConfigDict(env_prefix="CECI_", extra="ignore", frozen=True)

    host: str = Field(
        default="127.0.0.1",
        description="Interface to bind; loopback keeps the sidecar local to the robot's computer.",
    )
    port: int = Field(default=8000, ge=0, le=65535, description="TCP port (0: the OS picks one).")
    model_path: Path = Field(
        default=DEFAULT_CHECKPOINT,
        description="The CECI checkpoint loaded at start-up (default: the shipped model). "
        "The API takes no paths.",
    )
    max_body_bytes: int = Field(
        default=8 * 1024 * 1024,
        ge=1,
        description="Larger request bodies get 413 while they stream in, before parsing (up to "
        "as many bytes again are read and discarded first, so that a client that sends before "
        "it reads sees the 413).",
    )
    max_nodes: int = Field(
        default=20_000,
        ge=1,
        description="Graphs with more nodes get 413 before validation and inference.",
    )
    max_name_chars: int = Field(
        default=256,
        ge=1,
        description="Node ids, labels and raw labels longer than this many characters get 422.",
    )
    max_coordinate_m: float = Field(
        default=1.0e6,
        gt=0.0,
        allow_inf_nan=False,
        description="Coordinates (node and start positions) with an absolute value above this, "
        "in metres, get 422.",
    )
    workers: int = Field(
        default=1,
        ge=1,
        le=64,
        description="Worker processes of `ceci serve`, each with its own copy of the model, "
        "concurrency limit and queue.",
    )
    log_level: LogLevel = Field(
        default="info",
        description="Level of the JSON log lines (one per request, with its `X-Request-ID`) "
        "and of uvicorn's own messages.",
    )
    torch_threads: int | None = Field(
        default=1,
        ge=1,
        description="torch intra-op threads for inference; unset keeps torch's default (one "
        "per core). On a loaded machine with few cores, more threads cost more in OpenMP "
        "stalls than they gain (`bench/model_forward.py`).",
    )
    max_concurrency: int = Field(
        default=8,
        ge=1,
        description="Requests computed at once; `/healthz` and `/metrics` are never limited.",
    )
    max_queue: int = Field(
        default=32,
        ge=0,
        description="Requests that may wait for a free slot; any beyond get 503 with "
        "`Retry-After` at once.",
    )
    request_timeout_s: float = Field(
        default=30.0,
        gt=0.0,
        allow_inf_nan=False,
        description="Time limit of computing one answer, in seconds (504; the planner's work "
        "stops too); also the longest a request waits for a slot (503).",
    )
    inline_max_bytes: int = Field(
        default=64 * 1024,
        ge=0,
        description="Bodies of at most this many bytes are parsed and computed on the event "
        "loop (no worker-thread hop); larger ones in a worker thread, so that the loop keeps "
        "answering and the time limit can fire. 0: always a thread.",
    )
    body_timeout_s: float = Field(
        default=10.0,
        gt=0.0,
        allow_inf_nan=False,
        description="The body must arrive within this many seconds after the headers (408, "
        "connection closed). A request takes a concurrency slot only once its body is here.",
    )
    max_receiving: int = Field(
        default=64,
        ge=1,
        description="Requests that may be receiving their bodies at once; any beyond get 503 "
        "with `Retry-After`.",
    )
    header_timeout_s: float = Field(
        default=10.0,
        gt=0.0,
        allow_inf_nan=False,
        description="A connection must send a request's headers within this many seconds of "
        "opening or of that request's first byte (partial headers: 408; silence: closed).",
    )
    max_header_bytes: int = Field(
        default=64 * 1024,
        ge=1024,
        description="Request headers larger than this many bytes get 431 and the connection "
        "closes.",
    )
    keep_alive_s: float = Field(
        default=5.0,
        gt=0.0,
        allow_inf_nan=False,
        description="An idle keep-alive connection is closed after this many seconds "
        "(uvicorn's `timeout_keep_alive`).",
    )
    shutdown_grace_s: float = Field(
        default=30.0,
        gt=0.0,
        allow_inf_nan=False,
        description="On SIGTERM, requests in flight get this many seconds to finish; then "
        "they get a JSON 503 with `Retry-After` and their request id, their work is told to "
        "stop, and the process exits.",
    )
    allowed_hosts: Annotated[list[str] | None, NoDecode] = Field(
        default=None,
        description="Comma-separated `Host` values answered (names or addresses without the "
        "port; `*` any, `*.example.com` a domain; IPv6 with or without brackets); others get "
        "400, against DNS rebinding. Unset: the loopback names when `host` is a loopback "
        "address, else any.",
    )
    api_token: SecretStr | None = Field(
        default=None,
        description="When set, every route but `/healthz` (and the viewer's page and static "
        "files) needs `Authorization: Bearer <token>` (401 otherwise); compared in constant "
        "time.",
    )
    docs: bool = Field(
        default=True, description="Serve `/docs`, `/redoc` and `/openapi.json` (false: 404)."
    )
    viewer: bool | None = Field(
        default=None,
        description="Serve the browser viewer at `GET /viewer`. Unset: on when `host` is a "
        "loopback address, off otherwise.",
    )
    viewer_examples_dir: Path = Field(
        default=REPO_ROOT / "examples",
        description="The example graphs (`*.json`) the viewer offers; none when the folder is "
        "absent (the Docker image sets `/opt/ceci/examples`).",
    )
    metrics: bool = Field(
        default=True,
        description="Serve Prometheus metrics at `GET /metrics` (false: 404, and nothing is "
        "counted).",
    )
    label_weight: float = Field(
        default=0.9,
        ge=0.0,
        le=1.0,
        description="Weight of an annotated label against the context (0: context only, 1: "
        "the annotation alone); labels are read unless a request says "
        '`"use_labels": false`.',
    )
    open_vocab_weight: float = Field(
        default=0.5,
        ge=0.0,
        le=1.0,
        description="The same weight for a label matched by the open vocabulary.",
    )
    open_vocab_threshold: float = Field(
        default=0.7,
        ge=0.0,
        le=1.0,
        description="Cosine similarity at or above which an unknown label takes its nearest "
        "raw name's class.",
    )
    explain_top_k: int = Field(
        default=5,
        ge=1,
        le=100,
        description='Reasons listed per estimate with `"explain": true`.',
    )
    explain_max_nodes: int = Field(
        default=1000,
        ge=1,
        description='Larger graphs get 422 with `"explain": true`.',
    )
    fault_injection: str | None = Field(
        default=None,
        description="Test only: fault injection for the reliability tests (`delay=<s>`, "
        "`error`; see `service/api/faults.py`). Never set it in production.",
    )

    @property
    def viewer_enabled(self) -> bool:
        """`viewer` when set, else whether the service binds a loopback interface only."""
        return self.viewer if self.viewer is not None else is_loopback(self.host)

    @field_validator("log_level", mode="before")
    @classmethod
    def _lower_log_level(cls, value: object) -> object:
        return value.lower() if isinstance(value, str) else value

    @field_validator("api_token")
    @classmethod
    def _token_not_blank(cls, value: SecretStr | None) -> SecretStr | None:
        if value is not None and not value.get_secret_value().strip():
            raise ValueError("the API token must not be empty; unset CECI_API_TOKEN instead")
        return value

    @field_validator("allowed_hosts", mode="before")
    @classmethod
    def _split_hosts(cls, value: object) -> object:
        if isinstance(value, str):
            return [h.strip() for h in value.split(",") if h.strip()]
        return value

    @field_validator("allowed_hosts")
    @classmethod
    def _hosts_valid(cls, value: list[str] | None) -> list[str] | None:
        if value is None:
            return None
        if not value:
            raise ValueError("give at least one host, or unset CECI_ALLOWED_HOSTS")
        for host in value:
            if "*" in host[1:] or (host.startswith("*") and host != "*" and host[:2] != "*."):
                raise ValueError(f"host pattern {host!r}: use '*' or '*.domain'")
        # an IPv6 address arrives in brackets ("[::1]:8000"): compare it so
        return [
            f"[{h}]" if ":" in h and not h.startswith("[") else h for h in map(str.lower, value)
        ]

    def trusted_hosts(self) -> list[str]:
        """The Host values answered: `allowed_hosts`, else loopback names when bound to a
        loopback address, else any ("*")."""
        if self.allowed_hosts is not None:
            return list(self.allowed_hosts)
        if is_loopback(self.host):
            return list(LOOPBACK_HOSTS)
        return ["*"]

    @field_validator("fault_injection")
    @classmethod
    def _valid_faults(cls, value: str | None) -> str | None:
        if value is not None:
            parse_faults(value)  # raises ValueError naming the bad item
        return value
