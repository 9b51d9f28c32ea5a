"""Soak test: `ceci serve` on loopback under 8-32 clients sending a seeded mix of valid and bad
/affordance and /plan requests for a fixed time, beside clients sending an oversized plan (413)
and slow senders (408); then SIGTERM, which must exit 0. Results go to bench/soak_results.json;
exit status 1 when a valid request failed, a bad one got another status, or RSS grew >= 10%.

    python -m bench.soak [--seconds 60] [--clients 16] [--warmup-seconds 10]
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import threading
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

from bench.common import EXAMPLE, REPO_ROOT, building_json, percentile
from bench.live_server import LiveServer
from bench.plan_bounds import plan_body
from bench.slow_clients import SlowSender

RESULTS = REPO_ROOT / "bench" / "soak_results.json"

MAX_RSS_GROWTH = 0.10


@dataclass(frozen=True)
class Request:
    """One kind of request in the mix: what to send and the status it must get."""

    name: str
    path: str
    content: bytes
    expect: int
    weight: int


def request_mix() -> list[Request]:
    """The requests the clients draw from (by weight: ~75% valid, ~25% bad)."""
    office = json.loads(EXAMPLE.read_text(encoding="utf-8"))
    big = building_json(210)
    plan = {"graph": office, "task": "fetch a chair to drag", "start": {"node": "corridor"}}
    spec = {"category": "container_liquids", "affordance": "hot_liquids"}
    huge = json.loads(json.dumps(office))
    huge["nodes"][1]["position"] = [1e308, 0.0, 0.0]
    nan = {"id": "r", "layer": "room", "label": "r", "position": [math.nan, 0, 0]}  # dumps NaN
    mix: list[tuple[str, str, Any, int, int]] = [
        ("affordance_office", "/affordance", {"graph": office}, 200, 6),
        ("affordance_210_nodes", "/affordance", {"graph": big}, 200, 3),
        ("plan_text_task", "/plan", plan, 200, 6),
        (
            "plan_spec_task_210_nodes",
            "/plan",
            {**plan, "graph": big, "task": spec, "start": {"node": "room_0"}},
            200,
            3,
        ),
        ("bad_malformed_json", "/affordance", b'{"graph": {"nodes": [}', 422, 1),
        ("bad_nan", "/affordance", {"graph": {"nodes": [nan]}}, 422, 1),
        ("bad_1e308", "/affordance", {"graph": huge}, 422, 1),
        ("bad_extra_field", "/affordance", {"graph": office, "x": 1}, 422, 1),
        ("bad_start", "/plan", {**plan, "start": {"node": "attic"}}, 422, 1),
        ("bad_task", "/plan", {**plan, "task": "juggle"}, 422, 1),
    ]
    return [
        Request(n, path, b if isinstance(b, bytes) else json.dumps(b).encode(), expect, w)
        for n, path, b, expect, w in mix
    ]


def oversized_plan() -> Request:
    """A plan within every input limit that the planner's room limit refuses (413)."""
    return Request("bad_plan_too_large", "/plan", plan_body(9_999, True), 413, 1)


@dataclass
class Tally:
    """What the clients saw in the measured phase (guarded by `lock`)."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    sent: Counter[str] = field(default_factory=Counter)
    statuses: Counter[str] = field(default_factory=Counter)
    valid_errors: list[str] = field(default_factory=list)
    unexpected: list[str] = field(default_factory=list)
    latencies_ms: dict[str, list[float]] = field(default_factory=dict)
    total: int = 0


def _client(
    base_url: str,
    mix: Sequence[Request],
    seed: int,
    measure_from: float,
    stop_at: float,
    max_requests: int | None,
    tally: Tally,
) -> None:
    """Send requests drawn from `mix` until `stop_at`, tallying those after `measure_from`
    (out of the total with `max_requests` None: the oversized-plan clients)."""
    rng = random.Random(seed)
    weights = [r.weight for r in mix]
    headers = {"content-type": "application/json"}
    with httpx.Client(base_url=base_url, timeout=60.0) as http:
        while time.monotonic() < stop_at:
            req = rng.choices(mix, weights)[0]
            started = time.perf_counter()
            try:
                resp = http.post(req.path, content=req.content, headers=headers)
                status: int | str = resp.status_code
            except httpx.HTTPError as exc:
                status = type(exc).__name__
            elapsed_ms = (time.perf_counter() - started) * 1000.0
            if time.monotonic() < measure_from:
                continue  # warm-up
            with tally.lock:
                if max_requests is not None:
                    if tally.total >= max_requests:
                        return
                    tally.total += 1
                tally.sent[req.name] += 1
                tally.statuses[f"{req.name}:{status}"] += 1
                valid = req.expect == 200
                if status != req.expect:
                    (tally.valid_errors if valid else tally.unexpected).append(
                        f"{req.name}: {status}"
                    )
                elif valid:
                    tally.latencies_ms.setdefault(req.name, []).append(elapsed_ms)


def run(
    seconds: float,
    clients: int,
    warmup_s: float,
    max_requests: int,
    slow_senders: int = 4,
    oversized_clients: int = 1,
) -> dict[str, Any]:
    """Run the soak; its results."""
    mix = request_mix()
    tally = Tally()
    rss_samples: list[tuple[float, int]] = []
    stop_senders = threading.Event()
    with LiveServer(env={"CECI_LOG_LEVEL": "warning"}) as server:
        senders = [SlowSender(server.port, stop_senders) for _ in range(slow_senders)]
        for sender in senders:
            sender.start()
        t0 = time.monotonic()
        measure_from, stop_at = t0 + warmup_s, t0 + warmup_s + seconds
        big = [oversized_plan()]
        loads = [(mix, max_requests)] * clients + [(big, None)] * oversized_clients
        threads = [
            threading.Thread(
                target=_client,
                args=(server.base_url, m, 1000 + i, measure_from, stop_at, cap, tally),
                daemon=True,
            )
            for i, (m, cap) in enumerate(loads)
        ]
        for t in threads:
            t.start()
        time.sleep(max(0.0, measure_from - time.monotonic()))
        rss_start = server.rss_bytes() // 1024
        while time.monotonic() < stop_at and any(t.is_alive() for t in threads):
            time.sleep(min(5.0, max(0.0, stop_at - time.monotonic())))
            rss_samples.append(
                (round(time.monotonic() - measure_from, 1), server.rss_bytes() // 1024)
            )
        rss_end = server.rss_bytes() // 1024
        for t in threads:
            t.join(timeout=120)
        stop_senders.set()
        for sender in senders:
            sender.join(timeout=10)
        server.terminate()
        exit_code = server.wait(timeout_s=60)
    all_ms = [x for v in tally.latencies_ms.values() for x in v]
    growth = (rss_end - rss_start) / rss_start
    return {
        "config": {
            "seconds": seconds,
            "warmup_seconds": warmup_s,
            "clients": clients,
            "max_requests": max_requests,
            "server": "ceci serve, 127.0.0.1, one uvicorn worker, default settings",
            "slow_senders": slow_senders,
            "oversized_plan_clients": oversized_clients,
        },
        "slow_sender_connections": sum(s.connections for s in senders),
        "slow_sender_408s": sum(s.timeouts for s in senders),
        "requests": tally.total,
        "throughput_rps": round(tally.total / seconds, 1),
        "valid_requests": sum(len(v) for v in tally.latencies_ms.values())
        + len(tally.valid_errors),
        "valid_errors": len(tally.valid_errors),
        "valid_error_samples": tally.valid_errors[:20],
        "bad_requests": sum(n for k, n in tally.sent.items() if k.startswith("bad_")),
        "bad_unexpected_status": len(tally.unexpected),
        "bad_unexpected_samples": tally.unexpected[:20],
        "shed_503": sum(n for k, n in tally.statuses.items() if k.endswith(":503")),
        "statuses": dict(sorted(tally.statuses.items())),
        "latency_ms": {
            "all_valid": _summary(all_ms),
            **{name: _summary(v) for name, v in sorted(tally.latencies_ms.items())},
        },
        "rss_kib": {"start": rss_start, "end": rss_end, "samples": rss_samples},
        "rss_growth": round(growth, 4),
        "server_exit_code": exit_code,
        "ok": not tally.valid_errors and not tally.unexpected and growth < MAX_RSS_GROWTH,
    }


def _summary(values: Sequence[float]) -> dict[str, float | int]:
    if not values:
        return {"n": 0}
    return {
        "n": len(values),
        "p50": round(percentile(values, 50), 2),
        "p99": round(percentile(values, 99), 2),
        "max": round(max(values), 2),
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.soak", description=__doc__)
    parser.add_argument("--seconds", type=float, default=60.0, help="measured duration (<= 600)")
    parser.add_argument("--clients", type=int, default=16, help="concurrent clients (8..32)")
    parser.add_argument("--warmup-seconds", type=float, default=10.0, help="unmeasured warm-up")
    parser.add_argument("--max-requests", type=int, default=1_000_000, help="stop after this many")
    parser.add_argument("--out", type=Path, default=RESULTS, help="results JSON")
    parser.add_argument(
        "--slow-senders", type=int, default=4, help="connections trickling a body (0..16)"
    )
    parser.add_argument(
        "--oversized-clients", type=int, default=1, help="clients sending the 413 plan (0..4)"
    )
    args = parser.parse_args(argv)
    if not 0 <= args.slow_senders <= 16 or not 0 <= args.oversized_clients <= 4:
        parser.error("--slow-senders must be 0..16 and --oversized-clients 0..4")
    if not 8 <= args.clients <= 32:
        parser.error("--clients must be 8..32")
    if not 0 < args.seconds <= 600 or not 0 <= args.warmup_seconds <= 120:
        parser.error("--seconds must be in (0, 600] and --warmup-seconds in [0, 120]")
    a = args
    results = run(
        a.seconds, a.clients, a.warmup_seconds, a.max_requests, a.slow_senders, a.oversized_clients
    )
    args.out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    lat = results["latency_ms"]["all_valid"]
    rss = results["rss_kib"]
    r = results
    print(
        f"soak: {r['requests']} requests ({r['throughput_rps']} req/s); valid errors "
        f"{r['valid_errors']}, bad with unexpected status {r['bad_unexpected_status']}, shed "
        f"{r['shed_503']}; p50 {lat.get('p50')} ms, p99 {lat.get('p99')} ms; slow senders got "
        f"{r['slow_sender_408s']} 408s; RSS {rss['start'] / 1024:.1f} → "
        f"{rss['end'] / 1024:.1f} MiB; server exit {r['server_exit_code']}"
    )
    print(f"wrote {args.out}")
    return 0 if results["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
