"""Slow and misbehaving clients against `ceci serve` (a subprocess on loopback): a slot is taken
only once the body is here, and headers, bodies and idle connections have deadlines; an
over-limit body is read and discarded so a plain client sees its 413; SIGTERM answers what is
still running with a JSON 503 and the process exits."""

from __future__ import annotations

import json
import socket
import threading
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from bench.live_server import LiveServer
from tests.service.support import EXAMPLE_GRAPH

LIMITS = {
    "CECI_MAX_CONCURRENCY": "1",
    "CECI_MAX_QUEUE": "0",
    "CECI_MAX_RECEIVING": "3",
    "CECI_BODY_TIMEOUT_S": "1",
    "CECI_HEADER_TIMEOUT_S": "1",
    "CECI_KEEP_ALIVE_S": "1",
    "CECI_MAX_BODY_BYTES": "1000000",
    "CECI_LOG_LEVEL": "warning",
}
PLAN = {"task": "fetch a chair to drag", "start": {"node": "corridor"}}
JSON = {"content-type": "application/json"}


@pytest.fixture(scope="module")
def server() -> Iterator[LiveServer]:
    with LiveServer(env=LIMITS) as live:
        yield live


@pytest.fixture(scope="module")
def plan_body() -> bytes:
    graph = json.loads(EXAMPLE_GRAPH.read_text(encoding="utf-8"))
    return json.dumps({"graph": graph, **PLAN}).encode()


def connect(server: LiveServer) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", server.port), timeout=30)
    return sock


def slow_sender(server: LiveServer, declared: int = 10_000) -> socket.socket:
    """A connection that sent its headers and the first byte of its body, then stalls."""
    sock = connect(server)
    sock.sendall(
        b"POST /plan HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
        b"Content-Length: " + str(declared).encode() + b"\r\n\r\n{"
    )
    return sock


def read_response(sock: socket.socket) -> tuple[int, dict[str, str], bytes]:
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = sock.recv(65536)
        if not chunk:
            break
        data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    headers = dict(line.split(": ", 1) for line in lines[1:] if ": " in line)
    length = int(headers.get("content-length", "0"))
    while len(body) < length:
        chunk = sock.recv(65536)
        if not chunk:
            break
        body += chunk
    return int(lines[0].split()[1]), {k.lower(): v for k, v in headers.items()}, body


def test_slow_senders_hold_no_slot(server: LiveServer, plan_body: bytes) -> None:
    """With one slot and no queue, two stalled bodies still leave the slot to a whole request."""
    stalled = [slow_sender(server), slow_sender(server)]
    try:
        resp = httpx.post(f"{server.base_url}/plan", content=plan_body, headers=JSON, timeout=30)
        assert resp.status_code == 200, resp.text
    finally:
        for sock in stalled:
            sock.close()


def test_a_body_that_does_not_arrive_in_time_is_408(server: LiveServer) -> None:
    sock = slow_sender(server)
    with sock:
        status, headers, body = read_response(sock)
        assert status == 408
        assert headers["connection"] == "close" and "x-request-id" in headers
        (item,) = json.loads(body)["detail"]
        assert item["type"] == "body_timeout" and "CECI_BODY_TIMEOUT_S" in item["msg"]
        assert sock.recv(1) == b""  # closed


def test_too_many_bodies_arriving_at_once_are_shed(server: LiveServer) -> None:
    stalled = [slow_sender(server) for _ in range(3)]  # CECI_MAX_RECEIVING
    extra = slow_sender(server)
    try:
        status, headers, body = read_response(extra)
        assert status == 503 and headers["retry-after"] == "1"
        assert "CECI_MAX_RECEIVING" in json.loads(body)["detail"][0]["msg"]
    finally:
        for sock in [*stalled, extra]:
            sock.close()


def test_partial_headers_get_408_and_silence_is_closed(server: LiveServer) -> None:
    with connect(server) as partial:
        partial.sendall(b"POST /plan HTTP/1.1\r\nHost: 127.0.0.1\r\n")
        status, _, body = read_response(partial)
        assert status == 408
        assert json.loads(body)["detail"][0]["type"] == "header_timeout"
    with connect(server) as silent:
        assert silent.recv(1) == b""  # closed after CECI_HEADER_TIMEOUT_S, without a word


def test_an_idle_keep_alive_connection_is_closed(server: LiveServer) -> None:
    with connect(server) as sock:
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        status, _, _ = read_response(sock)
        assert status == 200
        assert sock.recv(1) == b""  # closed after CECI_KEEP_ALIVE_S


def test_oversized_headers_get_431(server: LiveServer) -> None:
    with connect(server) as sock:
        sock.sendall(
            b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Pad: " + b"a" * 70_000 + b"\r\n\r\n"
        )
        status, _, body = read_response(sock)
        assert status == 431
        assert "CECI_MAX_HEADER_BYTES" in json.loads(body)["detail"][0]["msg"]


def test_a_plain_client_sees_the_413_of_an_over_limit_body(server: LiveServer) -> None:
    """httpx sends the whole body before reading (no Expect: 100-continue): the server reads and
    discards it, so the client gets the answer, not a reset connection."""
    body = b'{"graph": {"nodes": [], "pad": "' + b"x" * 1_500_000 + b'"}}'
    resp = httpx.post(
        f"{server.base_url}/affordance",
        content=body,
        headers=JSON,
        timeout=30,
    )
    assert resp.status_code == 413
    assert resp.json()["detail"][0]["type"] == "body_too_large"


def test_head_answers_on_a_live_server(server: LiveServer) -> None:
    resp = httpx.head(f"{server.base_url}/healthz", timeout=10)
    assert resp.status_code == 200 and resp.content == b""


def test_sigterm_answers_a_request_past_the_grace_with_json_503_then_exits(
    plan_body: bytes,
) -> None:
    """The request's work (an injected 30 s delay, in a worker thread) outlives the 1 s grace:
    it gets 503 with Retry-After and its request id, and the process exits long before the
    delay would have ended."""
    env = {
        "CECI_FAULT_INJECTION": "delay=30",
        "CECI_SHUTDOWN_GRACE_S": "1",
        "CECI_INLINE_MAX_BYTES": "0",
        "CECI_LOG_LEVEL": "info",
    }
    result: dict[str, Any] = {}
    with LiveServer(env=env) as live:

        def call() -> None:
            try:
                result["resp"] = httpx.post(
                    f"{live.base_url}/plan",
                    content=plan_body,
                    headers={**JSON, "x-request-id": "robot-1.req-9"},
                    timeout=60,
                )
            except httpx.HTTPError as exc:
                result["error"] = exc

        client = threading.Thread(target=call)
        client.start()
        live.wait_for("injected delay starts", timeout_s=60)
        live.terminate()
        client.join(timeout=60)
        code = live.wait(timeout_s=25)  # well before the 30 s delay would end
        log = "\n".join(live.lines)
    assert "error" not in result, result.get("error")
    resp = result["resp"]
    assert resp.status_code == 503, resp.text
    assert resp.headers["retry-after"] and resp.headers["x-request-id"] == "robot-1.req-9"
    body = resp.json()
    assert body["request_id"] == "robot-1.req-9"
    assert body["detail"][0]["type"] == "shutting_down"
    assert code == 0, log[-2000:]
    assert "injected delay stopped" in log
