"""examples/client.py against a live `ceci serve` that sheds load (one slot, no queue, every
estimate slowed): a 503 is retried after its `Retry-After` with jittered back-off, the total wait
is bounded and giving up says so, and a 4xx is never retried."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from bench.live_server import LiveServer
from tests.examples.test_client import EXAMPLE_GRAPH, client_mod

BUSY_S = 3.0  # each estimate takes this long (fault injection): one request fills the server


@pytest.fixture(scope="module")
def server() -> Iterator[LiveServer]:
    env = {
        "CECI_MAX_CONCURRENCY": "1",
        "CECI_MAX_QUEUE": "0",
        "CECI_FAULT_INJECTION": f"delay={BUSY_S}",
        "CECI_INLINE_MAX_BYTES": "0",  # the injected delay waits in a worker, not on the loop
        "CECI_LOG_LEVEL": "warning",
    }
    with LiveServer(env=env) as live:
        yield live


@pytest.fixture
def graph() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(EXAMPLE_GRAPH.read_text("utf-8"))
    return data


def _occupy(server: LiveServer, graph: dict[str, Any]) -> threading.Thread:
    """Start a request that holds the one slot; return once the server sheds others."""

    def hold() -> None:
        while True:  # a probe below may take the slot first: then try again
            resp = httpx.post(server.base_url + "/affordance", json={"graph": graph}, timeout=60)
            if resp.status_code != 503:
                return

    worker = threading.Thread(target=hold, daemon=True)
    worker.start()
    probe = client_mod.CeciClient(server.base_url, retry=client_mod.NO_RETRY)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            probe._call_once("POST", "/affordance", {"graph": {"nodes": [], "edges": []}})
        except client_mod.RequestRejected as exc:
            if exc.status == 503:
                return worker
        time.sleep(0.02)
    pytest.fail("the server never shed a request")


def test_a_shed_request_is_retried_after_retry_after_and_then_served(
    server: LiveServer, graph: dict[str, Any]
) -> None:
    waits: list[tuple[int, float, int, float | None]] = []
    ceci = client_mod.CeciClient(
        server.base_url,
        retry=client_mod.RetryPolicy(max_attempts=20, max_wait_s=60.0),
        on_retry=lambda n, delay, exc: waits.append((n, delay, exc.status, exc.retry_after_s)),
    )
    blocker = _occupy(server, graph)
    estimates = ceci.affordance(graph)
    blocker.join(timeout=60)
    assert estimates.nodes  # served in the end
    assert waits, "the shed answer was not retried"
    assert [n for n, *_ in waits] == list(range(1, len(waits) + 1))
    for _, delay, status, retry_after in waits:
        assert status == 503 and retry_after is not None
        assert delay >= retry_after  # never sooner than the server asked


def test_the_total_wait_is_bounded_and_giving_up_says_so(
    server: LiveServer, graph: dict[str, Any]
) -> None:
    policy = client_mod.RetryPolicy(max_attempts=20, max_wait_s=1.5)
    ceci = client_mod.CeciClient(server.base_url, retry=policy)
    blocker = _occupy(server, graph)
    with pytest.raises(client_mod.ServiceBusy, match=r"^gave up after \d+ attempt") as info:
        ceci.affordance(graph)
    blocker.join(timeout=60)
    assert info.value.status == 503
    assert info.value.waited_s <= policy.max_wait_s
    assert info.value.attempts >= 1


def test_a_4xx_is_never_retried(server: LiveServer) -> None:
    retried: list[int] = []
    ceci = client_mod.CeciClient(server.base_url, on_retry=lambda n, d, e: retried.append(n))
    with pytest.raises(client_mod.RequestRejected) as info:
        ceci.affordance({"nodes": "not a list"})
    assert info.value.status == 422 and not isinstance(info.value, client_mod.ServiceBusy)
    assert retried == []


def test_the_command_line_says_when_it_retries_and_gives_up(
    server: LiveServer, graph: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = _occupy(server, graph)
    code = client_mod.main(
        [
            str(EXAMPLE_GRAPH),
            "fetch a chair to drag",
            "--start",
            "corridor",
            "--url",
            server.base_url,
            "--max-wait",
            "1.5",
        ]
    )
    blocker.join(timeout=60)
    err = capsys.readouterr().err
    assert code == 1
    assert "retry 1 in" in err and "error: gave up after" in err
