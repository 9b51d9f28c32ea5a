"""Slow senders against `ceci serve` on loopback: the p50/p99 of sequential POST /plan requests
(the example graph, one keep-alive connection) with `--senders` connections trickling a 10 kB
body a byte a second (reconnecting after each 408) against the same without them, alternating
for `--rounds` rounds; goal: the loaded p99 under twice the unloaded one.

    python -m bench.slow_clients [--senders 16] [--requests 300] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import socket
import statistics
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from bench.common import EXAMPLE, REPO_ROOT, percentile
from bench.live_server import LiveServer

RESULTS = REPO_ROOT / "bench" / "slow_clients_results.json"


class SlowSender(threading.Thread):
    """Keeps one connection that trickles a body, a byte a second, reconnecting when closed."""

    def __init__(self, port: int, stop: threading.Event):
        super().__init__(daemon=True)
        self.port = port
        self.stop = stop
        self.connections = 0
        self.timeouts = 0  # 408s received

    def run(self) -> None:
        head = (
            b"POST /plan HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
            b"Content-Length: 10000\r\n\r\n"
        )
        while not self.stop.is_set():
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=30) as sock:
                    self.connections += 1
                    sock.sendall(head)
                    sock.settimeout(1.0)
                    while not self.stop.is_set():
                        sock.sendall(b" ")
                        try:
                            data = sock.recv(4096)
                        except TimeoutError:
                            continue  # a second passed: send the next byte
                        if data.startswith(b"HTTP/1.1 408"):
                            self.timeouts += 1
                        break  # answered or closed: reconnect
            except OSError:
                time.sleep(0.1)


def run(senders: int, requests: int, rounds: int) -> dict[str, Any]:
    graph = json.loads(EXAMPLE.read_text(encoding="utf-8"))
    body = json.dumps(
        {"graph": graph, "task": "fetch a chair to drag", "start": {"node": "corridor"}}
    ).encode()
    phases: dict[str, list[dict[str, float]]] = {"unloaded": [], "loaded": []}
    total_connections = total_timeouts = 0
    with LiveServer(env={"CECI_LOG_LEVEL": "warning"}) as server:
        server.timed_posts("/plan", {"plan": body}, 50)  # warm-up
        for _ in range(rounds):
            ms = server.timed_posts("/plan", {"plan": body}, requests)["plan"]
            phases["unloaded"].append({"p50": percentile(ms, 50), "p99": percentile(ms, 99)})
            stop = threading.Event()
            pool = [SlowSender(server.port, stop) for _ in range(senders)]
            for s in pool:
                s.start()
            time.sleep(2.0)  # all connected and trickling
            ms = server.timed_posts("/plan", {"plan": body}, requests)["plan"]
            phases["loaded"].append({"p50": percentile(ms, 50), "p99": percentile(ms, 99)})
            stop.set()
            for s in pool:
                s.join(timeout=5)
            total_connections += sum(s.connections for s in pool)
            total_timeouts += sum(s.timeouts for s in pool)
    summary: dict[str, dict[str, Any]] = {
        name: {
            "p50_ms": round(statistics.median(r["p50"] for r in runs), 2),
            "p99_ms": round(statistics.median(r["p99"] for r in runs), 2),
            "rounds": [{k: round(v, 2) for k, v in r.items()} for r in runs],
        }
        for name, runs in phases.items()
    }
    ratio = summary["loaded"]["p99_ms"] / summary["unloaded"]["p99_ms"]
    return {
        "config": {
            "senders": senders,
            "requests_per_phase": requests,
            "rounds": rounds,
            "server": "ceci serve, 127.0.0.1, one worker, default settings",
        },
        **summary,
        "p99_ratio": round(ratio, 3),
        "sender_connections": total_connections,
        "sender_408s": total_timeouts,
        "ok": ratio < 2.0,
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.slow_clients", description=__doc__)
    parser.add_argument("--senders", type=int, default=16)
    parser.add_argument("--requests", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    results = run(args.senders, args.requests, args.rounds)
    args.out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    u, ld = results["unloaded"], results["loaded"]
    print(
        f"/plan, {args.requests} requests x {args.rounds} rounds: unloaded p50 {u['p50_ms']} ms "
        f"p99 {u['p99_ms']} ms; with {args.senders} slow senders p50 {ld['p50_ms']} ms "
        f"p99 {ld['p99_ms']} ms; p99 ratio {results['p99_ratio']} (goal < 2); "
        f"{results['sender_connections']} sender connections, {results['sender_408s']} got 408"
    )
    print(f"wrote {args.out}")
    return 0 if results["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
