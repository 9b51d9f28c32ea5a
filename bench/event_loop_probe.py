"""The event loop under label work, and the slot after a 504, on `ceci serve` (loopback).

Probe 1: `--clients` concurrent `POST /affordance`, each a body under `CECI_INLINE_MAX_BYTES`
whose objects all carry distinct made-up labels (fresh words every request, so no cache helps),
while one client GETs `/healthz` every `PROBE_INTERVAL_S`; `--busy` processes spin on the CPU
to load the host. Goal: the `/healthz` p99 under 100 ms.

Probe 2: `CECI_REQUEST_TIMEOUT_S=TIMEOUT_S`, `CECI_MAX_CONCURRENCY=1`, a body of `--timeout-labels`
distinct unknown labels (the open-vocabulary bound lifted to hold them all), then at once the
office example; goal: the example answered (200) within 0.5 s of the 504. Also reported: the CPU
seconds the server spends after the 504.

`--base DIR` runs the same probes on another checkout (e.g. a worktree of the previous commit),
in the same run, so the figures compare on the same host and load.

    python -m bench.event_loop_probe [--seconds 20] [--base /work/base24] [--out FILE]
"""

from __future__ import annotations

import argparse
import http.client
import json
import multiprocessing
import random
import string
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from bench.common import EXAMPLE, REPO_ROOT, Row, percentile
from bench.live_server import LiveServer

RESULTS = REPO_ROOT / "bench" / "event_loop_probe.json"
PROBE_INTERVAL_S = 0.02
HEALTHZ_P99_GOAL_MS = 100.0
NEXT_AFTER_504_GOAL_S = 0.5
# probe 2's time limit: well under the label work's own time (about 1.7 s on this host, with
# batched lookups), so that the request surely runs past it
TIMEOUT_S = 0.5
INLINE_MAX_BYTES = 64 * 1024  # the default CECI_INLINE_MAX_BYTES: bodies the old code ran inline
WHAT_HEALTHZ = "/healthz p99 under concurrent all-unknown-label /affordance requests"
WHAT_504 = "next request after a 504 (label work past the time limit)"
GOALS = {WHAT_HEALTHZ: f"<= {HEALTHZ_P99_GOAL_MS:g} ms", WHAT_504: f"<= {NEXT_AFTER_504_GOAL_S} s"}


def made_up_words(rng: random.Random, n: int) -> list[str]:
    """`n` distinct lower-case words of 7 to 10 letters."""
    words: set[str] = set()
    while len(words) < n:
        words.add("".join(rng.choice(string.ascii_lowercase) for _ in range(rng.randint(7, 10))))
    return list(words)


def unknown_label_body(rng: random.Random, objects: int) -> bytes:
    """An /affordance body: one building, a room per 20 objects, `objects` objects each labelled
    by a distinct made-up word (`use_labels` left at its default, true)."""
    rooms = max(1, objects // 20)
    nodes: list[dict[str, Any]] = [{"id": "b", "layer": "building", "label": "building"}]
    edges: list[dict[str, str]] = []
    for r in range(rooms):
        nodes.append({"id": f"r{r}", "layer": "room", "label": "office"})
        edges.append({"source": "b", "target": f"r{r}"})
    for i, word in enumerate(made_up_words(rng, objects)):
        nodes.append({"id": f"o{i}", "layer": "object", "label": word})
        edges.append({"source": f"r{i % rooms}", "target": f"o{i}"})
    return json.dumps({"graph": {"nodes": nodes, "edges": edges}}).encode()


def objects_within(limit_bytes: int, seed: int = 0) -> int:
    """The most objects whose body stays within `limit_bytes`."""
    n = 100
    while len(unknown_label_body(random.Random(seed), n + 10)) <= limit_bytes:
        n += 10
    return n


def _spin(stop: Any) -> None:
    while not stop.is_set():
        sum(range(10_000))


@contextmanager
def busy_host(processes: int) -> Iterator[None]:
    """`processes` CPU-bound processes while the block runs."""
    stop = multiprocessing.Event()
    procs = [
        multiprocessing.Process(target=_spin, args=(stop,), daemon=True) for _ in range(processes)
    ]
    for p in procs:
        p.start()
    try:
        yield
    finally:
        stop.set()
        for p in procs:
            p.join(timeout=10)


def _post(port: int, path: str, body: bytes, timeout_s: float) -> tuple[int, float]:
    """(status, seconds) of one POST on a fresh connection."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout_s)
    try:
        t0 = time.perf_counter()
        conn.request("POST", path, body, {"Content-Type": "application/json"})
        resp = conn.getresponse()
        resp.read()
        return resp.status, time.perf_counter() - t0
    finally:
        conn.close()


def healthz_probe(
    server: LiveServer, clients: int, objects: int, seconds: float, busy: int
) -> dict[str, Any]:
    """Probe 1 on a running server."""
    stop = threading.Event()
    answers: list[tuple[int, float]] = []
    lock = threading.Lock()

    def client(seed: int) -> None:
        rng = random.Random(seed)
        while not stop.is_set():
            body = unknown_label_body(rng, objects)
            got = _post(server.port, "/affordance", body, 120.0)
            with lock:
                answers.append(got)

    probes: list[float] = []
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=60)
    with busy_host(busy):
        threads = [threading.Thread(target=client, args=(i,), daemon=True) for i in range(clients)]
        for t in threads:
            t.start()
        time.sleep(0.5)  # the clients' first bodies are in
        deadline = time.perf_counter() + seconds
        while time.perf_counter() < deadline:
            t0 = time.perf_counter()
            conn.request("GET", "/healthz")
            conn.getresponse().read()
            probes.append((time.perf_counter() - t0) * 1e3)
            time.sleep(PROBE_INTERVAL_S)
        stop.set()
        for t in threads:
            t.join(timeout=180)
    conn.close()
    latencies = [s * 1e3 for _, s in answers]
    statuses: dict[str, int] = {}
    for status, _ in answers:
        statuses[str(status)] = statuses.get(str(status), 0) + 1
    return {
        "healthz_ms": {
            "n": len(probes),
            "p50": round(percentile(probes, 50), 2),
            "p99": round(percentile(probes, 99), 2),
            "max": round(max(probes), 2),
        },
        "affordance_ms": {
            "n": len(latencies),
            "p50": round(percentile(latencies, 50), 1) if latencies else None,
            "max": round(max(latencies), 1) if latencies else None,
        },
        "affordance_statuses": statuses,
    }


def after_timeout_probe(server: LiveServer, labels: int) -> dict[str, Any]:
    """Probe 2 on a server with a `TIMEOUT_S` limit and one slot."""
    big = unknown_label_body(random.Random(7), labels)
    small = json.dumps({"graph": json.loads(EXAMPLE.read_text(encoding="utf-8"))}).encode()
    status_big, big_s = _post(server.port, "/affordance", big, 120.0)
    cpu_at_answer = server.cpu_s()
    status_next, next_s = _post(server.port, "/affordance", small, 120.0)
    time.sleep(3.0)
    return {
        "body_mb": round(len(big) / 1e6, 2),
        "labels": labels,
        "first_status": status_big,
        "first_s": round(big_s, 2),
        "next_status": status_next,
        "next_s": round(next_s, 3),
        "cpu_s_after_answer": round(server.cpu_s() - cpu_at_answer, 2),
    }


def _server(tree: Path | None, env: dict[str, str]) -> LiveServer:
    """`ceci serve` of the current code, or of the checkout `tree`."""
    if tree is None:
        return LiveServer(env)
    return LiveServer({**env, "PYTHONPATH": str(tree)}, cwd=tree)


def measure(
    tree: Path | None, seconds: float, clients: int, busy: int, timeout_labels: int
) -> dict[str, Any]:
    """Both probes on the current code (`tree` None) or on the checkout `tree`."""
    objects = objects_within(INLINE_MAX_BYTES)
    quiet = {"CECI_LOG_LEVEL": "warning"}
    with _server(tree, quiet) as server:
        loop = healthz_probe(server, clients, objects, seconds, busy)
    loop["objects_per_body"] = objects
    limited = {
        **quiet,
        "CECI_REQUEST_TIMEOUT_S": str(TIMEOUT_S),
        "CECI_MAX_CONCURRENCY": "1",
        "CECI_OPEN_VOCAB_MAX_LABELS": str(timeout_labels),  # ignored by code without the bound
    }
    with _server(tree, limited) as server:
        timeout = after_timeout_probe(server, timeout_labels)
    return {"event_loop": loop, "after_504": timeout}


def rows(results: dict[str, Any]) -> list[Row]:
    """The bench rows of the current code's figures (the base's in the details)."""
    new, base = results["new"], results.get("base")
    p99 = new["event_loop"]["healthz_ms"]["p99"]
    after = new["after_504"]
    ok_next = after["first_status"] == 504 and after["next_status"] == 200
    base_note = {} if base is None else {"base": base}
    return [
        Row(
            WHAT_HEALTHZ,
            GOALS[WHAT_HEALTHZ],
            f"{p99:.1f} ms"
            + ("" if base is None else f" (base {base['event_loop']['healthz_ms']['p99']:.1f} ms)"),
            p99 <= HEALTHZ_P99_GOAL_MS,
            {"new": new["event_loop"], **base_note, "config": results["config"]},
        ),
        Row(
            WHAT_504,
            GOALS[WHAT_504],
            f"{after['next_s']:.3f} s ({after['first_status']} then {after['next_status']})"
            + (
                ""
                if base is None
                else f" (base {base['after_504']['next_s']:.3f} s, {base['after_504']['first_status']} then {base['after_504']['next_status']})"
            ),
            ok_next and after["next_s"] <= NEXT_AFTER_504_GOAL_S,
            {"new": after, **base_note, "config": results["config"]},
        ),
    ]


def _describe(tree: Path) -> str:
    """`tree` and its commit."""
    try:
        commit = subprocess.run(
            ["git", "-C", str(tree), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=30,
        ).stdout.strip()
    except OSError:
        commit = ""
    return f"{tree} ({commit})" if commit else str(tree)


def run(
    seconds: float = 20.0,
    clients: int = 4,
    busy: int = 1,
    timeout_labels: int = 18_981,
    base: Path | None = None,
) -> dict[str, Any]:
    config = {
        "seconds": seconds,
        "clients": clients,
        "busy_processes": busy,
        "timeout_labels": timeout_labels,
        "server": "ceci serve, 127.0.0.1, one worker",
        "base": _describe(base) if base is not None else None,
    }
    out: dict[str, Any] = {"config": config}
    if base is not None:
        out["base"] = measure(base, seconds, clients, busy, timeout_labels)
    out["new"] = measure(None, seconds, clients, busy, timeout_labels)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=20.0, help="probe 1's duration per tree")
    p.add_argument("--clients", type=int, default=4)
    p.add_argument("--busy", type=int, default=1, help="CPU-spinning processes during probe 1")
    p.add_argument("--timeout-labels", type=int, default=18_981)
    p.add_argument("--base", type=Path, default=None, help="another checkout to probe too")
    p.add_argument("--out", type=Path, default=RESULTS)
    args = p.parse_args(argv)
    results = run(args.seconds, args.clients, args.busy, args.timeout_labels, args.base)
    for row in rows(results):
        print(f"{row.what}: {row.measured} (goal {row.goal}, met {row.met})")
    args.out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
