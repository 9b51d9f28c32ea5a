"""Security defaults: loopback bind, the optional bearer token, checkpoints loaded only from the
configured path with `weights_only=True`, no file paths in the API, switchable docs, and
byte-identical answers to identical requests.
"""

from __future__ import annotations

import copy
import os
import re
from pathlib import Path
from typing import Any

import pytest
import torch
from fastapi.testclient import TestClient

import service.api.middleware.auth
from model.nn.predictor import DEFAULT_CHECKPOINT
from service.api.app import StartupError, create_app
from service.api.config import Settings
from service.api.openapi_export import openapi_document
from tests.service.support import CHECKPOINT, make_settings

TOKEN = "s3cret-token-with-enough-entropy"
PLAN_BODY = {"task": "fetch a chair to drag", "start": {"node": "corridor"}}
GUARDED = [
    ("post", "/affordance"),
    ("post", "/plan"),
    ("get", "/readyz"),
    ("get", "/taxonomy"),
    ("get", "/docs"),
    ("get", "/openapi.json"),
    ("get", "/no-such-route"),
]


def test_default_bind_is_loopback(monkeypatch: pytest.MonkeyPatch) -> None:
    for key in [k for k in os.environ if k.startswith("CECI_")]:
        monkeypatch.delenv(key)
    settings = Settings()
    assert settings.host == "127.0.0.1"
    assert settings.api_token is None and settings.docs is True
    assert settings.fault_injection is None  # the test-only hook is off by default


# -------------------------------------------------------------------- bearer token
@pytest.fixture(scope="module")
def token_client() -> Any:
    with TestClient(create_app(make_settings(api_token=TOKEN))) as c:
        yield c


def _call(client: TestClient, method: str, path: str, graph: dict[str, Any], **kw: Any) -> Any:
    if method == "post":
        body = {"graph": graph, **(PLAN_BODY if path == "/plan" else {})}
        return client.post(path, json=body, **kw)
    return client.get(path, **kw)


@pytest.mark.parametrize(("method", "path"), GUARDED)
def test_token_is_required_everywhere_but_healthz(
    token_client: TestClient, graph: dict[str, Any], method: str, path: str
) -> None:
    missing = _call(token_client, method, path, graph)
    assert missing.status_code == 401
    assert missing.headers["www-authenticate"].startswith("Bearer ")
    assert missing.json()["detail"][0]["loc"] == ["header", "authorization"]
    for wrong in (f"Bearer {TOKEN}x", f"Bearer {TOKEN[:-1]}", f"Basic {TOKEN}", "Bearer"):
        resp = _call(token_client, method, path, graph, headers={"Authorization": wrong})
        assert resp.status_code == 401, wrong
        assert 'error="invalid_token"' in resp.headers["www-authenticate"]
    right = _call(token_client, method, path, graph, headers={"Authorization": f"Bearer {TOKEN}"})
    assert right.status_code == (404 if path == "/no-such-route" else 200), right.text


def test_healthz_needs_no_token(token_client: TestClient) -> None:
    assert token_client.get("/healthz").status_code == 200


def test_token_is_compared_in_constant_time(
    token_client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[tuple[bytes, bytes]] = []
    real = service.api.middleware.auth.hmac.compare_digest

    def spy(a: bytes, b: bytes) -> bool:
        calls.append((a, b))
        return real(a, b)

    monkeypatch.setattr(service.api.middleware.auth.hmac, "compare_digest", spy)
    token_client.get("/readyz", headers={"Authorization": "Bearer guess"})
    assert calls == [(b"guess", TOKEN.encode())]


def test_no_token_configured_means_no_auth(client: TestClient) -> None:
    assert client.get("/readyz").status_code == 200


def test_empty_token_is_refused_as_a_setting() -> None:
    with pytest.raises(ValueError, match="must not be empty"):
        make_settings(api_token="  ")


# -------------------------------------------------------------------- checkpoints
def test_checkpoint_loads_from_the_configured_path_with_weights_only(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    seen: list[tuple[Path, Any]] = []
    real = torch.load

    def spy(path: Any, *args: Any, **kwargs: Any) -> Any:
        seen.append((Path(path), kwargs.get("weights_only")))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(torch, "load", spy)
    with TestClient(create_app(make_settings(model_path=CHECKPOINT))) as c:
        assert c.get("/readyz").status_code == 200
    assert seen == [(CHECKPOINT, True)]


class _Payload:
    """Unpickling this would run `_ran`: a checkpoint must never do that."""

    def __reduce__(self) -> tuple[Any, tuple[()]]:
        return (_ran, ())


RAN: list[bool] = []


def _ran() -> None:
    RAN.append(True)


def test_checkpoint_with_pickled_code_is_refused_without_running_it(tmp_path: Path) -> None:
    raw = torch.load(DEFAULT_CHECKPOINT, map_location="cpu", weights_only=True)
    raw["data_summary"] = {"evil": _Payload()}
    path = tmp_path / "pickled_code.pt"
    torch.save(raw, path)
    with (
        pytest.raises(StartupError, match=r"pickled_code\.pt"),
        TestClient(create_app(make_settings(model_path=path))),
    ):
        pass
    assert RAN == []


_PATHLIKE = re.compile(r"path|file|dir|url|uri|checkpoint|model|weights", re.IGNORECASE)


def _properties(schema: Any, components: dict[str, Any], seen: set[str]) -> list[str]:
    """Every property name reachable from a schema (following $ref once each)."""
    if isinstance(schema, list):
        return [p for s in schema for p in _properties(s, components, seen)]
    if not isinstance(schema, dict):
        return []
    names: list[str] = []
    ref = schema.get("$ref")
    if isinstance(ref, str):
        name = ref.rsplit("/", 1)[-1]
        if name not in seen:
            seen.add(name)
            names += _properties(components[name], components, seen)
    for key, value in schema.items():
        if key == "properties" and isinstance(value, dict):
            names += list(value)
        if key != "examples":
            names += _properties(value, components, seen)
    return names


def test_no_request_field_takes_a_path(client: TestClient, graph: dict[str, Any]) -> None:
    doc = openapi_document(create_app(make_settings()))
    components = doc["components"]["schemas"]
    fields: list[str] = []
    for ops in doc["paths"].values():
        for op in ops.values():
            fields += _properties(op.get("requestBody", {}), components, set())
            fields += [p["name"] for p in op.get("parameters", [])]
    assert fields and "graph" in fields
    assert [f for f in fields if _PATHLIKE.search(f)] == []
    resp = client.post("/affordance", json={"graph": graph, "model_path": "/etc/passwd"})
    assert resp.status_code == 422
    assert resp.json()["detail"][0]["loc"] == ["body", "model_path"]


# --------------------------------------------------------------------------- docs
@pytest.mark.parametrize("path", ["/docs", "/redoc", "/openapi.json"])
def test_docs_can_be_switched_off(monkeypatch: pytest.MonkeyPatch, path: str) -> None:
    monkeypatch.setenv("CECI_DOCS", "false")
    assert Settings().docs is False
    off = TestClient(create_app(make_settings(docs=False)))
    on = TestClient(create_app(make_settings(docs=True)))
    assert off.get(path).status_code == 404
    assert on.get(path).status_code == 200


# -------------------------------------------------------------------- determinism
@pytest.mark.parametrize(("path", "extra"), [("/affordance", {}), ("/plan", PLAN_BODY)])
def test_identical_requests_get_identical_bytes(
    client: TestClient, graph: dict[str, Any], path: str, extra: dict[str, Any]
) -> None:
    body = {"graph": graph, **extra}
    first = client.post(path, json=body)
    second = client.post(path, json=copy.deepcopy(body))
    with TestClient(create_app(make_settings())) as fresh:
        third = fresh.post(path, json=body)
    assert first.status_code == 200
    assert first.content == second.content == third.content
