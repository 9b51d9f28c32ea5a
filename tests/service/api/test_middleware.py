"""Request ids, the JSON request log, and the 413 limits (body bytes and graph nodes)."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from starlette.types import Message

from service.api.app import create_app
from service.api.middleware.request_log import REQUEST_LOGGER_NAME
from tests.service.support import captured_json_log, make_settings


@pytest.fixture
def log_lines() -> Iterator[list[dict[str, Any]]]:
    with captured_json_log(REQUEST_LOGGER_NAME) as lines:
        yield lines


def test_request_id_is_echoed(client: TestClient) -> None:
    resp = client.get("/healthz", headers={"X-Request-ID": "robot-7.req-42"})
    assert resp.headers["x-request-id"] == "robot-7.req-42"


@pytest.mark.parametrize("sent", [None, "bad id with spaces", "x" * 200])
def test_request_id_is_generated_when_absent_or_unusable(
    client: TestClient, sent: str | None
) -> None:
    headers = {"X-Request-ID": sent} if sent is not None else {}
    rid = client.get("/healthz", headers=headers).headers["x-request-id"]
    assert len(rid) == 32 and int(rid, 16) >= 0
    assert rid != sent


def test_one_json_log_line_per_request(
    client: TestClient, graph: dict[str, Any], log_lines: list[dict[str, Any]]
) -> None:
    client.post("/affordance", json={"graph": graph}, headers={"X-Request-ID": "abc-1"})
    client.get("/readyz")
    assert len(log_lines) == 2
    first, second = log_lines
    assert first["request_id"] == "abc-1"
    assert first["route"] == "/affordance"
    assert first["method"] == "POST"
    assert first["status"] == 200
    assert isinstance(first["duration_ms"], float) and first["duration_ms"] >= 0.0
    assert second["route"] == "/readyz" and second["status"] == 200


@pytest.fixture(scope="module")
def small_client() -> Iterator[TestClient]:
    """Limits: 4 KiB bodies, 10 nodes."""
    with TestClient(create_app(make_settings(max_body_bytes=4096, max_nodes=10))) as c:
        yield c


def test_declared_content_length_over_limit_is_413(small_client: TestClient) -> None:
    payload = json.dumps({"graph": {"nodes": [], "pad": "x" * 5000}}).encode()
    resp = small_client.post(
        "/affordance", content=payload, headers={"content-type": "application/json"}
    )
    assert resp.status_code == 413
    (item,) = resp.json()["detail"]
    assert item["type"] == "body_too_large" and "4096" in item["msg"]
    assert "x-request-id" in resp.headers


def test_body_without_content_length_over_limit_is_413(
    small_client: TestClient, log_lines: list[dict[str, Any]]
) -> None:
    def chunks() -> Iterator[bytes]:  # httpx sends it chunked, with no Content-Length
        yield b'{"graph": {"nodes": [], "pad": "'
        yield b"x" * 8192
        yield b'"}}'

    resp = small_client.post(
        "/affordance", content=chunks(), headers={"content-type": "application/json"}
    )
    assert resp.status_code == 413
    assert resp.json()["detail"][0]["type"] == "body_too_large"
    # refused while the body arrives, before routing: the log names the path
    assert log_lines[-1]["status"] == 413 and log_lines[-1]["path"] == "/affordance"


def test_streamed_body_is_refused_before_it_is_all_received() -> None:
    sent: list[Message] = []
    received = 0

    async def receive() -> Message:  # 100 chunks of 1 KiB
        nonlocal received
        received += 1
        return {"type": "http.request", "body": b"x" * 1024, "more_body": received < 100}

    async def send(message: Message) -> None:
        sent.append(message)

    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": "POST",
        "scheme": "http",
        "path": "/plan",
        "raw_path": b"/plan",
        "root_path": "",
        "query_string": b"",
        "headers": [(b"host", b"testserver"), (b"content-type", b"application/json")],
        "client": ("127.0.0.1", 50000),
        "server": ("127.0.0.1", 8000),
        "state": {},
    }
    app = create_app(make_settings(max_body_bytes=4096))  # no lifespan: no model either
    asyncio.run(app(scope, receive, send))
    assert sent[0]["status"] == 413  # not 503 (not ready): the route never ran
    assert json.loads(sent[1]["body"])["detail"][0]["type"] == "body_too_large"
    # read on (and discarded) while within twice the limit, so that a plain client sees the
    # 413; stopped at the first chunk past 8 KiB, not at the end of the 100 KiB
    assert received == 9


@pytest.mark.parametrize(
    ("path", "extra"),
    [
        ("/affordance", {}),
        ("/plan", {"task": "fetch a chair to drag", "start": {"node": "n0"}}),
    ],
)
def test_too_many_nodes_is_413(small_client: TestClient, path: str, extra: dict[str, Any]) -> None:
    tiny = {"nodes": [{"id": f"n{i}", "layer": "room", "label": "room"} for i in range(11)]}
    resp = small_client.post(path, json={"graph": tiny, **extra})
    assert resp.status_code == 413
    (item,) = resp.json()["detail"]
    assert item["loc"] == ["body", "graph", "nodes"] and item["type"] == "graph_too_large"
    assert "11 nodes" in item["msg"] and "at most 10" in item["msg"]


def test_bad_content_length_is_400(small_client: TestClient) -> None:
    resp = small_client.post(
        "/affordance",
        content=b"{}",
        headers={"content-type": "application/json", "content-length": "-2"},
    )
    assert resp.status_code == 400
    assert resp.json()["detail"][0]["loc"] == ["header", "content-length"]
