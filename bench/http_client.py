"""A stdlib-only load client, run as its own process: POST one body repeatedly over keep-alive.

`python -m bench.http_client --port P --path /affordance --body FILE [--requests N]
[--concurrency C] [--warmup W] [--budget-s S]` prints one JSON object: per-request latencies
(seconds, warm-up excluded), error count, status counts and the wall time of the timed part.
Each of the C threads holds one HTTP/1.1 connection to 127.0.0.1. Every loop is bounded by
the request count and by the time budget.
"""

from __future__ import annotations

import argparse
import http.client
import json
import sys
import threading
import time
from collections import Counter


def _one(conn: http.client.HTTPConnection, path: str, body: bytes) -> tuple[int, int]:
    """POST once; returns (status, body length). Raises on transport errors."""
    conn.request("POST", path, body=body, headers={"Content-Type": "application/json"})
    resp = conn.getresponse()
    data = resp.read()
    return resp.status, len(data)


def run_load(
    port: int,
    path: str,
    body: bytes,
    requests: int,
    concurrency: int,
    warmup: int,
    budget_s: float,
) -> dict[str, object]:
    """`requests` timed POSTs in total, spread over `concurrency` threads, after `warmup` each."""
    latencies: list[list[float]] = [[] for _ in range(concurrency)]
    statuses: list[Counter[int]] = [Counter() for _ in range(concurrency)]
    errors = [0] * concurrency
    per_thread = [
        requests // concurrency + (i < requests % concurrency) for i in range(concurrency)
    ]
    barrier = threading.Barrier(concurrency + 1, timeout=budget_s + 120)

    def worker(i: int) -> None:
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
        try:
            for _ in range(warmup):
                _one(conn, path, body)
        except (OSError, http.client.HTTPException):
            errors[i] += 1
            conn.close()
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
        barrier.wait()
        deadline = time.perf_counter() + budget_s
        for _ in range(per_thread[i]):
            if time.perf_counter() > deadline:
                break
            t0 = time.perf_counter()
            try:
                status, _ = _one(conn, path, body)
            except (OSError, http.client.HTTPException):
                errors[i] += 1
                conn.close()
                conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
                continue
            latencies[i].append(time.perf_counter() - t0)
            statuses[i][status] += 1
            if status != 200:
                errors[i] += 1
        conn.close()

    threads = [threading.Thread(target=worker, args=(i,), daemon=True) for i in range(concurrency)]
    for t in threads:
        t.start()
    barrier.wait()
    start = time.perf_counter()
    for t in threads:
        t.join(timeout=budget_s + 120)
    wall = time.perf_counter() - start
    all_status: Counter[int] = Counter()
    for c in statuses:
        all_status.update(c)
    return {
        "latencies_s": [x for lat in latencies for x in lat],
        "errors": sum(errors),
        "statuses": {str(k): v for k, v in sorted(all_status.items())},
        "wall_s": wall,
        "concurrency": concurrency,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--path", required=True)
    p.add_argument("--body", required=True, help="file holding the JSON request body")
    p.add_argument("--requests", type=int, default=200)
    p.add_argument("--concurrency", type=int, default=1)
    p.add_argument("--warmup", type=int, default=5, help="untimed requests per thread")
    p.add_argument("--budget-s", type=float, default=20.0)
    args = p.parse_args(argv)
    with open(args.body, "rb") as f:
        body = f.read()
    out = run_load(
        args.port,
        args.path,
        body,
        args.requests,
        max(1, args.concurrency),
        args.warmup,
        args.budget_s,
    )
    json.dump(out, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
