"""A client that hangs up mid-upload is no server error: `ceci serve` counts it as 499
(`client_disconnected`), logs it at info, and adds nothing to the 5xx series."""

from __future__ import annotations

import json
import re
import socket
import time
import urllib.request

from bench.live_server import LiveServer

DISCONNECTS = 10


def _statuses(port: int) -> dict[str, float]:
    """`ceci_http_requests_total` summed per status."""
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=10) as resp:
        text = resp.read().decode()
    out: dict[str, float] = {}
    for line in text.splitlines():
        m = re.match(r'ceci_http_requests_total\{.*status="(\d+)".*\} ([0-9.e+]+)', line)
        if m:
            out[m[1]] = out.get(m[1], 0.0) + float(m[2])
    return out


def _hang_up_mid_upload(port: int) -> None:
    """Declare a 5,000-byte body, send 20 bytes of it, close."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(
            b"POST /affordance HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
            b"Content-Length: 5000\r\n\r\n" + b'{"graph": {"nodes": '
        )


def test_mid_upload_disconnects_are_499s_at_info_and_no_5xx() -> None:
    with LiveServer(env={"CECI_LOG_LEVEL": "info"}) as server:
        before = _statuses(server.port)
        for _ in range(DISCONNECTS):
            _hang_up_mid_upload(server.port)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            after = _statuses(server.port)
            if after.get("499", 0.0) - before.get("499", 0.0) >= DISCONNECTS:
                break
            time.sleep(0.1)
        fivexx = sum(v - before.get(s, 0.0) for s, v in after.items() if s.startswith("5"))
        assert after.get("499", 0.0) - before.get("499", 0.0) == DISCONNECTS
        assert fivexx == 0
        logged = [
            json.loads(line)
            for line in server.lines
            if line.startswith("{") and '"client_disconnected"' in line
        ]
        assert len(logged) == DISCONNECTS
        assert {(x["level"], x["status"]) for x in logged} == {("info", 499)}
        assert not [line for line in server.lines if '"level":"error"' in line]
