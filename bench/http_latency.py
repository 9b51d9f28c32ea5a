"""End-to-end HTTP rows: `ceci serve` (one uvicorn worker, the shipped checkpoint) on 127.0.0.1,
loaded from a separate client process over keep-alive connections (`client_load`). The ratio
rows divide the /affordance p50 by one `bench.model_forward.PlainGCN` forward on the same graph,
timed in this process while the server idles."""

from __future__ import annotations

import http.client
import json
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import httpx

from bench.common import REPO_ROOT, Row, building_json, percentile, skipped
from bench.live_server import LiveServer, LiveServerError
from model.paths import DEFAULT_CHECKPOINT

PLAN_ROOMS = 8
OBSERVED = 20  # observations in the "obs200" body
PLAN_CATEGORY = ("chair", "dragged")
FILLER_CLASS = "table"  # a class with no affordance category
GOALS = {
    "aff200": "p50 <= 4 ms, p99 <= 10 ms",
    "obs200": "<= 1.2x",
    "plan200": "p50 <= 6 ms",
    "aff10k": "p50 <= 60 ms",
    "ratio200": "<= 1.0x",
    "ratio10k": "<= 1.0x",
    "throughput": ">= 300 req/s, 0 errors",
    "rss": "<= 450 MB",
    "cold": "<= 4 s",
}
WHAT = {
    "aff200": "/affordance over HTTP, 200 nodes",
    "obs200": f"/affordance over HTTP, 200 nodes, p50 with {OBSERVED} observations vs none",
    "plan200": f"/plan over HTTP, 200 nodes, {PLAN_ROOMS} candidate rooms",
    "aff10k": "/affordance over HTTP, 10,000 nodes",
    "ratio200": "/affordance p50 vs one 9-layer GCNConv forward (width 128), 200 nodes",
    "ratio10k": "/affordance p50 vs one 9-layer GCNConv forward (width 128), 10,000 nodes",
    "throughput": "/affordance throughput, 200 nodes, 8 concurrent clients",
    "rss": "serving process peak RSS after the load",
    "cold": "cold start (process start to /readyz 200)",
}


class BenchServerError(RuntimeError):
    """A load run or a sanity request failed; the message says how."""


def client_load(
    port: int, path: str, body: bytes, requests: int, concurrency: int, warmup: int, budget_s: float
) -> dict[str, Any]:
    """`requests` timed POSTs spread over `concurrency` threads (one HTTP/1.1 connection each,
    `warmup` untimed POSTs first), bounded by `budget_s`: latencies (s), errors, statuses, wall."""
    latencies: list[float] = []
    statuses: Counter[int] = Counter()
    errors = [0]
    lock = threading.Lock()
    barrier = threading.Barrier(concurrency + 1, timeout=budget_s + 120)

    def post(conn: http.client.HTTPConnection) -> int:
        conn.request("POST", path, body=body, headers={"Content-Type": "application/json"})
        resp = conn.getresponse()
        resp.read()
        return resp.status

    def worker(count: int) -> None:
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
        deadline = float("inf")
        for i in range(-warmup, count):
            if i == 0:
                barrier.wait()
                deadline = time.perf_counter() + budget_s
            if time.perf_counter() > deadline:
                break
            t0 = time.perf_counter()
            try:
                status = post(conn)
            except (OSError, http.client.HTTPException):
                status = 0
                conn.close()
                conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
            with lock:
                errors[0] += status != 200 if i >= 0 else status == 0
                if i >= 0 and status:
                    latencies.append(time.perf_counter() - t0)
                    statuses[status] += 1
        if count == 0:
            barrier.wait()
        conn.close()

    counts = [requests // concurrency + (i < requests % concurrency) for i in range(concurrency)]
    threads = [threading.Thread(target=worker, args=(c,), daemon=True) for c in counts]
    for t in threads:
        t.start()
    barrier.wait()
    start = time.perf_counter()
    for t in threads:
        t.join(timeout=budget_s + 120)
    return {
        "latencies_s": latencies,
        "errors": errors[0],
        "statuses": {str(k): v for k, v in sorted(statuses.items())},
        "wall_s": time.perf_counter() - start,
        "concurrency": concurrency,
    }


_CLIENT = (
    "import json, sys; from bench.http_latency import client_load\n"
    "a = json.loads(sys.argv[1]); a[2] = open(a[2], 'rb').read()\n"
    "json.dump(client_load(*a), sys.stdout)"
)


def load(
    srv: LiveServer,
    path: str,
    body_file: Path,
    requests: int,
    concurrency: int = 1,
    warmup: int = 5,
    budget_s: float = 20.0,
) -> dict[str, Any]:
    """`client_load` in its own process, plus the server's CPU ms per request (warm-up
    included): steadier than wall-clock latency on a busy machine."""
    args = [srv.port, path, str(body_file), requests, concurrency, warmup, budget_s]
    cpu0 = srv.cpu_s()
    out = subprocess.run(
        [sys.executable, "-c", _CLIENT, json.dumps(args)],
        cwd=REPO_ROOT,
        capture_output=True,
        timeout=budget_s + 180,
        check=False,
    )
    if out.returncode != 0:
        raise BenchServerError(f"the load client failed ({out.returncode}): {out.stderr[-2000:]!r}")
    result: dict[str, Any] = json.loads(out.stdout)
    served = len(result["latencies_s"]) + warmup * concurrency
    result["server_cpu_ms_per_request"] = (srv.cpu_s() - cpu0) * 1e3 / max(served, 1)
    return result


def plan_graph(nodes: int = 200, rooms_with_targets: int = PLAN_ROOMS) -> dict[str, Any]:
    """A synthetic building whose chairs lie in exactly its first `rooms_with_targets` rooms
    (chairs elsewhere become `FILLER_CLASS`; such a room without one gets one)."""
    graph = building_json(nodes, seed=2)
    chair = PLAN_CATEGORY[0]
    by_id = {n["id"]: n for n in graph["nodes"]}
    rooms = [n["id"] for n in graph["nodes"] if n["layer"] == "room"]
    keep = set(rooms[:rooms_with_targets])
    contents: dict[str, list[str]] = {r: [] for r in rooms}
    for e in graph.get("edges", []):
        inside = e.get("relation", "contains") == "contains" and e["source"] in contents
        if inside and by_id[e["target"]]["layer"] == "object":
            contents[e["source"]].append(e["target"])
    for room, objs in contents.items():
        for oid in objs:
            if by_id[oid]["label"] == chair and room not in keep:
                by_id[oid]["label"] = FILLER_CLASS
        if room in keep and objs and not any(by_id[o]["label"] == chair for o in objs):
            by_id[objs[0]]["label"] = chair
    return graph


def observations(graph: Mapping[str, Any], count: int = OBSERVED) -> list[dict[str, Any]]:
    """`count` observations of the graph's objects of an affordance category (the first
    affordance afforded, the others not), in graph order."""
    from model.taxonomy.taxonomy import load_taxonomy

    tax = load_taxonomy()
    out: list[dict[str, Any]] = []
    for n in graph["nodes"]:
        cat = tax.category_of(n["label"]) if n["layer"] == "object" else None
        if cat is not None and len(out) < count:
            affords = {a: i == 0 for i, a in enumerate(cat.affordances)}
            out.append({"node": n["id"], "affords": affords})
    return out


def _observation_row(
    srv: LiveServer, plain: Path, observed: Path, rounds: int = 3
) -> dict[str, Any]:
    """p50 of the body with observations over that of the plain one, alternating `rounds`
    times: the median ratio and each round's p50s (ms)."""
    pairs = []
    for _ in range(rounds):
        a = _latency(load(srv, "/affordance", plain, requests=150, warmup=10, budget_s=6))
        b = _latency(load(srv, "/affordance", observed, requests=150, warmup=10, budget_s=6))
        pairs.append((a["p50_ms"], b["p50_ms"]))
    ratios = sorted(b / a for a, b in pairs)
    return {"ratio": ratios[len(ratios) // 2], "p50_ms_pairs": pairs}


def _latency(result: Mapping[str, Any]) -> dict[str, Any]:
    """p50 and p99 in ms of a load run, with its counts (none ok: BenchServerError)."""
    lat = [x * 1e3 for x in result["latencies_s"]]
    if not lat:
        raise BenchServerError(f"no successful request: {dict(result)!r}")
    return {
        "p50_ms": percentile(lat, 50),
        "p99_ms": percentile(lat, 99),
        "requests": len(lat),
        "errors": result["errors"],
        "server_cpu_ms_per_request": result["server_cpu_ms_per_request"],
    }


def _ratio_row(key: str, srv: LiveServer, body_file: Path, graph: Any, rounds: int, n: int) -> Row:
    """The /affordance p50 over one reference GCN forward's median on the same graph, in
    alternating rounds (`n` requests, then min(n, 10) forwards) so drift hits both alike."""
    from bench.model_forward import prepare

    forward, info = prepare(graph)
    forward()  # warm-up
    latencies: list[float] = []
    forwards: list[float] = []
    for _ in range(rounds):
        r = load(srv, "/affordance", body_file, requests=n, warmup=1, budget_s=20)
        latencies += [x * 1e3 for x in r["latencies_s"]]
        for _ in range(min(n, 10)):
            t0 = time.perf_counter()
            forward()
            forwards.append((time.perf_counter() - t0) * 1e3)
    if not latencies:
        raise BenchServerError("no successful request in the ratio rounds")
    p50, gcn = percentile(latencies, 50), percentile(forwards, 50)
    ratio = p50 / gcn
    return Row(
        WHAT[key],
        GOALS[key],
        f"{ratio:.2f}x ({p50:.2f} ms vs {gcn:.2f} ms)",
        ratio <= 1.0,
        {
            "ratio": ratio,
            "request_p50_ms": p50,
            "gcn_forward_median_ms": gcn,
            "requests": len(latencies),
            "forwards": len(forwards),
            "rounds": rounds,
            **info,
        },
    )


def run(cold_starts: int = 3, env: Mapping[str, str] | None = None) -> list[Row]:
    """Every HTTP row; when the server fails, every row is skipped, saying why."""
    with tempfile.TemporaryDirectory(prefix="ceci-bench-") as tmp:
        try:
            return _run(Path(tmp), cold_starts, env)
        except (BenchServerError, LiveServerError, subprocess.TimeoutExpired, OSError) as exc:
            why = f"server error: {str(exc).splitlines()[0][:200]}"
            rows = [skipped(WHAT[k], GOALS[k], why) for k in GOALS]
            rows[0].details["error"] = str(exc)[-3000:]
            return rows


def _run(work: Path, cold_starts: int, env: Mapping[str, str] | None) -> list[Row]:
    small, big = building_json(200, seed=1), building_json(10_000, seed=1)
    plan = {
        "graph": plan_graph(200),
        "task": {"category": PLAN_CATEGORY[0], "affordance": PLAN_CATEGORY[1]},
        "start": {"node": "room_0"},
    }
    files: dict[str, dict[str, Any]] = {"aff200": {"graph": small}, "aff10k": {"graph": big}}
    files["plan200"] = plan
    files["obs200"] = {"graph": small, "observations": observations(small)}
    for name, body in files.items():
        (work / f"{name}.json").write_text(json.dumps(body), encoding="utf-8")
    aff_small, aff_big, plan_small, obs_small = (work / f"{n}.json" for n in files)
    common = {"weights": DEFAULT_CHECKPOINT.name, "env": dict(env or {})}
    args = ["--model-path", str(DEFAULT_CHECKPOINT)]

    def row(key: str, measured: str, met: bool, details: dict[str, Any]) -> Row:
        return Row(WHAT[key], GOALS[key], measured, met, {**details, **common})

    rows: list[Row] = []
    colds: list[float] = []
    with LiveServer(env, args) as srv:
        colds.append(srv.cold_start_s)
        s = _latency(load(srv, "/affordance", aff_small, requests=400, warmup=20, budget_s=10))
        ok = s["p50_ms"] <= 4.0 and s["p99_ms"] <= 10.0 and s["errors"] == 0
        measured = f"p50 {s['p50_ms']:.2f} ms, p99 {s['p99_ms']:.2f} ms"
        rows.append(row("aff200", measured, ok, {**s, "nodes": len(small["nodes"])}))
        o = _observation_row(srv, aff_small, obs_small)
        measured = f"{o['ratio']:.2f}x (median of {len(o['p50_ms_pairs'])} alternating rounds)"
        rows.append(row("obs200", measured, o["ratio"] <= 1.2, o))
        resp = httpx.post(
            f"{srv.base_url}/plan",
            content=plan_small.read_bytes(),
            headers={"Content-Type": "application/json"},
            timeout=30,
        )
        if resp.status_code != 200:
            raise BenchServerError(f"/plan returned {resp.status_code}: {resp.text[:500]}")
        s = _latency(load(srv, "/plan", plan_small, requests=300, warmup=20, budget_s=10))
        measured = f"p50 {s['p50_ms']:.2f} ms (p99 {s['p99_ms']:.2f} ms)"
        ok = s["p50_ms"] <= 6.0 and s["errors"] == 0
        order_len = len(resp.json()["room_order"])
        rows.append(row("plan200", measured, ok, {**s, "room_order_len": order_len}))
        s = _latency(load(srv, "/affordance", aff_big, requests=30, warmup=2, budget_s=15))
        measured = f"p50 {s['p50_ms']:.1f} ms (p99 {s['p99_ms']:.1f} ms)"
        size = {"nodes": len(big["nodes"]), "body_bytes": aff_big.stat().st_size}
        ok = s["p50_ms"] <= 60.0 and s["errors"] == 0
        rows.append(row("aff10k", measured, ok, {**s, **size}))
        rows.append(_ratio_row("ratio200", srv, aff_small, small, rounds=6, n=50))
        rows.append(_ratio_row("ratio10k", srv, aff_big, big, rounds=3, n=6))
        r = load(srv, "/affordance", aff_small, requests=4000, concurrency=8, warmup=5, budget_s=8)
        s = _latency(r)
        rps = s["requests"] / r["wall_s"]
        extra = {
            "req_per_s": rps,
            "ok": int(r["statuses"].get("200", 0)),
            "statuses": r["statuses"],
        }
        measured = f"{rps:.0f} req/s, {r['errors']} errors"
        ok = rps >= 300 and r["errors"] == 0
        rows.append(row("throughput", measured, ok, {**s, **extra, "wall_s": r["wall_s"]}))
        hwm, rss = srv.peak_rss_bytes() / 1e6, srv.rss_bytes() / 1e6
        rows.append(row("rss", f"{hwm:.0f} MB", hwm <= 450, {"vm_hwm_mb": hwm, "vm_rss_mb": rss}))
    for _ in range(max(0, cold_starts - 1)):
        with LiveServer(env, args) as srv:
            colds.append(srv.cold_start_s)
    cold = sorted(colds)[len(colds) // 2]
    measured = f"{cold:.2f} s (median of {len(colds)}, max {max(colds):.2f} s)"
    rows.append(row("cold", measured, cold <= 4.0, {"median_s": cold, "runs_s": colds}))
    return rows
