"""SIGTERM on `ceci serve`: the request in flight completes with 200, then the process exits 0,
with one worker and with two (`CECI_WORKERS=2`, uvicorn's supervisor).

The server runs as a subprocess with the test-only `CECI_FAULT_INJECTION=delay=2`, which makes
each prediction log "injected delay starts" and sleep 2 s: the signal is sent once that line
shows the request is inside inference.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import httpx
import pytest

from bench.live_server import LiveServer


def _wait_for_count(server: LiveServer, text: str, count: int, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while sum(text in line for line in server.lines) < count:
        assert time.monotonic() < deadline, f"fewer than {count} {text!r}:\n{server.tail()}"
        time.sleep(0.1)


@pytest.mark.parametrize("workers", [1, 2])
def test_sigterm_drains_the_request_in_flight_then_exits_0(
    example_graph_data: dict[str, Any], workers: int
) -> None:
    result: dict[str, Any] = {}
    env = {
        "CECI_FAULT_INJECTION": "delay=2",
        "CECI_LOG_LEVEL": "info",
        "CECI_WORKERS": str(workers),
    }
    with LiveServer(env=env) as server:
        _wait_for_count(server, '"model loaded"', workers, timeout_s=90)

        def call() -> None:
            try:
                result["resp"] = httpx.post(
                    f"{server.base_url}/affordance", json={"graph": example_graph_data}, timeout=60
                )
            except httpx.HTTPError as exc:  # reported by the assertion below
                result["error"] = exc

        client = threading.Thread(target=call)
        client.start()
        server.wait_for("injected delay starts", timeout_s=60)
        server.terminate()
        client.join(timeout=60)
        code = server.wait(timeout_s=60)
        log = "\n".join(server.lines)
    assert "error" not in result, result.get("error")
    resp = result["resp"]
    assert resp.status_code == 200, resp.text
    assert {n["id"] for n in resp.json()["nodes"]} >= {"chair_1", "chair_2"}
    assert code == 0, log[-2000:]
    assert log.count("Shutting down") == workers
