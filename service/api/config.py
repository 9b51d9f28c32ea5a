"""Service settings, read from `CECI_*` environment variables (`ceci serve` flags override them)."""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, PrivateAttr, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from model.paths import DEFAULT_CHECKPOINT
from model.taxonomy.label_space import LabelSpaces, load_label_spaces
from service.api.faults import parse_faults

LogLevel = Literal["critical", "error", "warning", "info", "debug"]
LOOPBACK_HOSTS = ("localhost", "127.0.0.1", "[::1]")  # as Host carries them (IPv6 in brackets)


def is_loopback(host: str) -> bool:
    """Whether an interface to bind is loopback: `localhost`, 127.0.0.0/8 or ::1."""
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
        default="127.0.0.1", description="Interface to bind; loopback keeps the sidecar local."
    )
    port: int = Field(default=8000, ge=0, le=65535, description="TCP port (0: the OS picks one).")
    model_path: Path = Field(
        default=DEFAULT_CHECKPOINT,
        description="The CECI checkpoint loaded at start-up. The API takes no paths.",
    )
    max_body_bytes: int = Field(
        default=8 * 1024 * 1024,
        ge=1,
        description="Larger bodies get 413 as they stream in.",
    )
    max_nodes: int = Field(
        default=20_000, ge=1, description="Graphs with more nodes get 413 before validation."
    )
    max_name_chars: int = Field(
        default=256, ge=1, description="Node ids, labels and raw labels longer than this get 422."
    )
    max_coordinate_m: float = Field(
        default=1.0e6,
        gt=0.0,
        allow_inf_nan=False,
        description="Coordinates (nodes, start) beyond this absolute value, in metres, get 422.",
    )
    workers: int = Field(
        default=1,
        ge=1,
        le=64,
        description="Worker processes of `ceci serve`, each with its own model and limits.",
    )
    log_level: LogLevel = Field(
        default="info", description="Level of the JSON request log and of uvicorn's messages."
    )
    torch_threads: int | None = Field(
        default=1,
        ge=1,
        description="torch intra-op threads for inference; unset: torch's default (one per core).",
    )
    blas_threads: int | None = Field(
        default=1,
        ge=1,
        description="numpy/scipy BLAS threads (threadpoolctl), as torch's are capped; unset: "
        "the library's default (one per core).",
    )
    max_concurrency: int = Field(
        default=8,
        ge=1,
        description="Requests computed at once; `/healthz` and `/metrics` are never limited.",
    )
    max_queue: int = Field(
        default=32,
        ge=0,
        description="Requests that may wait for a slot; any beyond get 503 with `Retry-After`.",
    )
    request_timeout_s: float = Field(
        default=30.0,
        gt=0.0,
        allow_inf_nan=False,
        description="Seconds to compute one answer (504, the work stops); also the longest "
        "wait for a slot (503).",
    )
    inline_max_bytes: int = Field(
        default=64 * 1024,
        ge=0,
        description="Bodies up to this size, of our own graph format, with no explanation "
        "asked and no label new to the open vocabulary, are computed on the event loop; the "
        "rest in a worker thread (0: always).",
    )
    work_threads: int = Field(
        default=2,
        ge=1,
        description="Worker threads computing answers at once; fewer keep the event loop (and "
        "`/healthz`) prompt while label work runs, more use more cores.",
    )
    body_timeout_s: float = Field(
        default=10.0,
        gt=0.0,
        allow_inf_nan=False,
        description="Seconds for the body to arrive after the headers (else 408, connection "
        "closed); a request takes a slot only once its body is here.",
    )
    max_receiving: int = Field(
        default=64,
        ge=1,
        description="Requests receiving their bodies at once; any beyond get 503.",
    )
    header_timeout_s: float = Field(
        default=10.0,
        gt=0.0,
        allow_inf_nan=False,
        description="Seconds to send a request's headers from the connection's opening or the "
        "request's first byte (partial headers: 408; silence: closed).",
    )
    max_header_bytes: int = Field(
        default=64 * 1024, ge=1024, description="Larger request headers get 431 and a close."
    )
    keep_alive_s: float = Field(
        default=5.0,
        gt=0.0,
        allow_inf_nan=False,
        description="Idle keep-alive connections close after this many seconds.",
    )
    shutdown_grace_s: float = Field(
        default=30.0,
        gt=0.0,
        allow_inf_nan=False,
        description="On SIGTERM, seconds for requests in flight to finish; then they get 503 "
        "with `Retry-After` and their request id, their work stops, and the process exits.",
    )
    allowed_hosts: Annotated[list[str] | None, NoDecode] = Field(
        default=None,
        description="Comma-separated `Host` values answered (no port; `*` any, `*.example.com` "
        "a domain); others get 400, against DNS rebinding. Unset: the loopback names when "
        "`host` is loopback, else any.",
    )
    api_token: SecretStr | None = Field(
        default=None,
        description="When set, every route but `/healthz` and the viewer's files needs "
        "`Authorization: Bearer <token>` (else 401), compared in constant time.",
    )
    docs: bool = Field(
        default=True, description="Serve `/docs`, `/redoc` and `/openapi.json` (false: 404)."
    )
    viewer: bool | None = Field(
        default=None,
        description="Serve the viewer at `GET /viewer`. Unset: on when `host` is loopback.",
    )
    viewer_examples_dir: Path = Field(
        default=Path(__file__).parent / "examples",
        description="The example graphs (`*.json`) the viewer offers, if the folder exists "
        "(default: the package's own, the same in a wheel as in a checkout).",
    )
    metrics: bool = Field(
        default=True,
        description="Serve Prometheus metrics at `GET /metrics` (false: 404, nothing counted).",
    )
    label_weight: float = Field(
        default=0.9,
        ge=0.0,
        le=1.0,
        description="Weight of an annotated label against the context (0: context only); "
        'labels are read unless a request says `"use_labels": false`.',
    )
    open_vocab_weight: float = Field(
        default=0.5, ge=0.0, le=1.0, description="The same for an open-vocabulary match."
    )
    open_vocab_threshold: float = Field(
        default=0.7,
        ge=0.0,
        le=1.0,
        description="Cosine similarity from which an unknown label takes its nearest's class.",
    )
    open_vocab_max_labels: int = Field(
        default=4096,
        ge=0,
        description="Distinct unknown labels one request may look up in the open vocabulary "
        "(batched, checking the time limit between batches); the rest stay unknown, with a "
        "warning.",
    )
    labelspace: Path | None = Field(
        default=None,
        description="Hydra label space naming Spark-DSG objects' `semantic_label` ids: a YAML "
        "file (`label_names: [{label, name}]`), or a folder of them that a request's "
        "`labelspace` picks by name. A graph's own labelspaces come first, then the request's. "
        "A bad file stops start-up.",
    )
    _label_spaces: LabelSpaces | None = PrivateAttr(default=None)
    explain_top_k: int = Field(
        default=5, ge=1, le=100, description='Reasons per estimate with `"explain": true`.'
    )
    explain_max_nodes: int = Field(
        default=1000, ge=1, description='Larger graphs get 422 with `"explain": true`.'
    )
    fault_injection: str | None = Field(
        default=None,
        description="Test only: `delay=<s>`, `error` (`service/api/faults.py`).",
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
        """The Host values answered: `allowed_hosts`, else loopback names on loopback, else "*"."""
        if self.allowed_hosts is not None:
            return list(self.allowed_hosts)
        if is_loopback(self.host):
            return list(LOOPBACK_HOSTS)
        return ["*"]

    @field_validator("labelspace")
    @classmethod
    def _label_spaces_valid(cls, value: Path | None) -> Path | None:
        if value is not None:
            load_label_spaces(value)  # LabelSpaceError (a ValueError) names the file and line
        return value

    @model_validator(mode="after")
    def _read_label_spaces(self) -> Settings:
        if self.labelspace is not None:
            self._label_spaces = load_label_spaces(self.labelspace)
        return self

    @property
    def label_spaces(self) -> LabelSpaces | None:
        """The label spaces of `labelspace`, read when the settings were."""
        return self._label_spaces

    @field_validator("fault_injection")
    @classmethod
    def _valid_faults(cls, value: str | None) -> str | None:
        if value is not None:
            parse_faults(value)  # raises ValueError naming the bad item
        return value
