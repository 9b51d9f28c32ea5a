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

    # Interface to bind; 127.0.0.1 keeps the sidecar local to the robot's computer.
    host: str = "127.0.0.1"
    # TCP port (0 lets the OS pick one).
    port: int = Field(default=8000, ge=0, le=65535)
    # The CECI checkpoint loaded at start-up (default: the shipped model). The API takes no paths.
    model_path: Path = DEFAULT_CHECKPOINT
    # Requests with a larger body get 413 while the body streams in, before it is parsed.
    max_body_bytes: int = Field(default=8 * 1024 * 1024, ge=1)
    # Graphs with more nodes get 413 before validation and inference.
    max_nodes: int = Field(default=20_000, ge=1)
    # Node ids, labels and raw labels longer than this many characters get 422.
    max_name_chars: int = Field(default=256, ge=1)
    # Coordinates (node and start positions) with an absolute value above this, in metres, get 422.
    max_coordinate_m: float = Field(default=1.0e6, gt=0.0, allow_inf_nan=False)
    # Worker processes of `ceci serve`, each with its own copy of the model (and its own
    # concurrency limit and queue).
    workers: int = Field(default=1, ge=1, le=64)
    # Level of the JSON log lines (and of uvicorn's own messages).
    log_level: LogLevel = "info"
    # torch intra-op threads for inference. 1 by default: with 2 threads on a loaded 2-core
    # machine OpenMP stalls cost far more than they gain (bench/model_forward.py); None keeps
    # torch's default (one per core).
    torch_threads: int | None = Field(default=1, ge=1)
    # Requests handled at once; /healthz is never limited.
    max_concurrency: int = Field(default=8, ge=1)
    # Requests that may wait for a free slot; any beyond get 503 with Retry-After at once.
    max_queue: int = Field(default=32, ge=0)
    # Time limit of one request (receiving its body and computing the answer) → 504; also the
    # longest a request waits for a slot (→ 503).
    request_timeout_s: float = Field(default=30.0, gt=0.0, allow_inf_nan=False)
    # Requests whose body has at most this many bytes are parsed and computed on the event loop
    # (no worker-thread hop, ~1 ms less CPU per request under load); larger ones in a worker
    # thread, so the loop keeps answering and the time limit can fire. 0: always a thread.
    inline_max_bytes: int = Field(default=64 * 1024, ge=0)
    # The body must arrive within this long after the headers (→ 408). A request takes a
    # concurrency slot only once its body is here.
    body_timeout_s: float = Field(default=10.0, gt=0.0, allow_inf_nan=False)
    # Requests that may be receiving their body at once; any beyond get 503 with Retry-After.
    max_receiving: int = Field(default=64, ge=1)
    # A connection must send a request's headers within this long of opening or of starting
    # that request (else it is closed; partial headers get 408); also the longest a new
    # connection may stay silent.
    header_timeout_s: float = Field(default=10.0, gt=0.0, allow_inf_nan=False)
    # Request headers larger than this many bytes get 431 and the connection closes.
    max_header_bytes: int = Field(default=64 * 1024, ge=1024)
    # An idle keep-alive connection is closed after this long (uvicorn's timeout_keep_alive).
    keep_alive_s: float = Field(default=5.0, gt=0.0, allow_inf_nan=False)
    # On SIGTERM, requests in flight get this long to finish; then they get 503 and their work
    # is told to stop.
    shutdown_grace_s: float = Field(default=30.0, gt=0.0, allow_inf_nan=False)
    # Host header values (names or addresses, without the port; "*" any, "*.example.com" a
    # domain; IPv6 with or without brackets) the service answers; others get 400, against DNS
    # rebinding. Comma-separated.
    # Unset: the loopback names when `host` is a loopback address, else any.
    allowed_hosts: Annotated[list[str] | None, NoDecode] = None
    # When set, every route but /healthz needs `Authorization: Bearer <token>` (else 401).
    api_token: SecretStr | None = None
    # Serve /docs, /redoc and /openapi.json (false → 404).
    docs: bool = True
    # Serve the browser viewer at /viewer (see `viewer_enabled`). Unset: on when `host` is a
    # loopback address, off otherwise.
    viewer: bool | None = None
    # The example graphs the viewer offers (`*.json`); none when the folder is absent.
    viewer_examples_dir: Path = REPO_ROOT / "examples"
    # Serve Prometheus metrics at GET /metrics (false → 404, and nothing is counted).
    metrics: bool = True
    # Label evidence (issue 13, model/taxonomy/label_evidence.py): the weight of an annotated
    # label against the context (0: context only, 1: the annotation alone), and of a label
    # matched by the open vocabulary; labels are read unless a request says "use_labels": false.
    label_weight: float = Field(default=0.9, ge=0.0, le=1.0)
    open_vocab_weight: float = Field(default=0.5, ge=0.0, le=1.0)
    # Cosine similarity at or above which an unknown label takes its nearest raw name's class.
    open_vocab_threshold: float = Field(default=0.7, ge=0.0, le=1.0)
    # "explain": true: reasons per estimate, and the largest graph explained (else 422).
    explain_top_k: int = Field(default=5, ge=1, le=100)
    explain_max_nodes: int = Field(default=1000, ge=1)
    # Test-only fault injection for the reliability tests (`delay=<s>`, `error`); never set it in
    # production. See service/faults.py.
    fault_injection: str | None = None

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
