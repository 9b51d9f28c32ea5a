"""End-to-end HTTP benchmarks: `ceci serve` (uvicorn, one worker) on 127.0.0.1, a client process.

The server runs as `python -m service.cli.main serve --port <free port>` with the shipped checkpoint
(or, when it is absent, a random-weight checkpoint written to a temporary folder, marked in the
results). The load comes from `bench.http_client` in a separate process, over keep-alive
connections. Rows: /affordance latency at 200 and 10,000 nodes, /plan latency at 200 nodes
with 8 candidate rooms, the /affordance latencies at 200 and 10,000 nodes as ratios to one
forward pass of a plain torch_geometric 9-layer GCNConv network at width 128 on the same graph
(`bench.reference_gcn`, timed in this process while the server idles), throughput with 8
concurrent clients, the server's peak RSS after that load (VmHWM) and the cold start (process
start until /readyz answers 200).
"""

from __future__ import annotations

import http.client
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bench.common import (
    DEFAULT_CHECKPOINT,
    REPO_ROOT,
    Row,
    building_json,
    percentile,
    random_network,
    skipped,
)
from bench.live_server import free_port, proc_status_kb

READY_TIMEOUT_S = 60.0
SERVICE_CLI = ("-m", "service.cli.main")
PLAN_ROOMS = 8
PLAN_CATEGORY = ("chair", "dragged")
FILLER_CLASS = "table"  # a class with no affordance category


class BenchServerError(RuntimeError):
    """The service could not be started or did not become ready; the message has its log tail."""


@dataclass
class Server:
    """A running `ceci serve` process."""

    proc: subprocess.Popen[bytes]
    port: int
    cold_start_s: float
    log_path: Path

    def vm_hwm_mb(self) -> float:
        """Peak resident set size of the server process (VmHWM), in MB (10^6 bytes)."""
        return proc_status_kb(self.proc.pid, "VmHWM") * 1024 / 1e6

    def vm_rss_mb(self) -> float:
        return proc_status_kb(self.proc.pid, "VmRSS") * 1024 / 1e6

    def cpu_s(self) -> float:
        """User + system CPU seconds the server process has used (all its threads)."""
        with open(f"/proc/{self.proc.pid}/stat", encoding="ascii") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _get_status(port: int, path: str, timeout: float = 2.0) -> int:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    try:
        conn.request("GET", path)
        resp = conn.getresponse()
        resp.read()
        return resp.status
    finally:
        conn.close()


def _log_tail(path: Path, chars: int = 2000) -> str:
    try:
        return path.read_text(errors="replace")[-chars:]
    except OSError:
        return ""


@contextmanager
def serve(
    model_path: Path,
    workdir: Path,
    env: Mapping[str, str] | None = None,
    launcher: Sequence[str] = SERVICE_CLI,
) -> Iterator[Server]:
    """Start `ceci serve` on a free loopback port; yield once /readyz is 200; stop it after.

    `launcher` is what runs the CLI after the interpreter (default `-m service.cli.main`), e.g. a
    script that patches the service before calling `service.cli.main.main`.
    """
    port = free_port()
    log_path = workdir / f"serve-{port}.log"
    cmd = [
        sys.executable,
        *launcher,
        "serve",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--model-path",
        str(model_path),
    ]
    full_env = {**os.environ, **(env or {})}
    with open(log_path, "wb") as log:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=REPO_ROOT, env=full_env, stdout=log, stderr=log)
        try:
            cold = _wait_ready(proc, port, t0, log_path)
            yield Server(proc, port, cold, log_path)
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)


def _wait_ready(proc: subprocess.Popen[bytes], port: int, t0: float, log_path: Path) -> float:
    """Seconds from `t0` until GET /readyz is 200, polling every 10 ms (bounded)."""
    while time.perf_counter() - t0 < READY_TIMEOUT_S:
        if proc.poll() is not None:
            raise BenchServerError(
                f"ceci serve exited with {proc.returncode}:\n{_log_tail(log_path)}"
            )
        try:
            if _get_status(port, "/readyz", timeout=1.0) == 200:
                return time.perf_counter() - t0
        except OSError:
            pass
        time.sleep(0.01)
    raise BenchServerError(
        f"/readyz not 200 within {READY_TIMEOUT_S:.0f} s:\n{_log_tail(log_path)}"
    )


def load(
    port: int,
    path: str,
    body_file: Path,
    requests: int,
    concurrency: int = 1,
    warmup: int = 5,
    budget_s: float = 20.0,
) -> dict[str, Any]:
    """Run `bench.http_client` in its own process; its JSON result."""
    cmd = [
        sys.executable,
        "-m",
        "bench.http_client",
        "--port",
        str(port),
        "--path",
        path,
        "--body",
        str(body_file),
        "--requests",
        str(requests),
        "--concurrency",
        str(concurrency),
        "--warmup",
        str(warmup),
        "--budget-s",
        str(budget_s),
    ]
    out = subprocess.run(
        cmd, cwd=REPO_ROOT, capture_output=True, timeout=budget_s + 180, check=False
    )
    if out.returncode != 0:
        raise BenchServerError(f"http_client failed ({out.returncode}): {out.stderr[-2000:]!r}")
    result: dict[str, Any] = json.loads(out.stdout)
    return result


def _load(
    srv: Server,
    path: str,
    body_file: Path,
    requests: int,
    concurrency: int = 1,
    warmup: int = 5,
    budget_s: float = 20.0,
) -> dict[str, Any]:
    """`load` plus the server's CPU milliseconds per request (warm-up requests included).

    CPU time per request barely moves when other processes share the cores, so it is a
    steadier figure than wall-clock latency on a busy machine.
    """
    cpu0 = srv.cpu_s()
    result = load(srv.port, path, body_file, requests, concurrency, warmup, budget_s)
    served = len(result["latencies_s"]) + warmup * concurrency
    result["server_cpu_ms_per_request"] = (srv.cpu_s() - cpu0) * 1e3 / max(served, 1)
    return result


def plan_graph(nodes: int = 200, rooms_with_targets: int = PLAN_ROOMS) -> dict[str, Any]:
    """A synthetic building whose task-category objects lie in exactly `rooms_with_targets` rooms.

    Category objects outside the first `rooms_with_targets` rooms become `FILLER_CLASS`; each of
    those rooms with none gets its first object turned into one.
    """
    graph = building_json(nodes, seed=2)
    category_class = PLAN_CATEGORY[0]
    by_id = {n["id"]: n for n in graph["nodes"]}
    rooms = [n["id"] for n in graph["nodes"] if n["layer"] == "room"]
    keep = set(rooms[:rooms_with_targets])
    contents: dict[str, list[str]] = {r: [] for r in rooms}
    for e in graph.get("edges", []):
        rel = e.get("relation", "contains")
        if (
            rel == "contains"
            and e["source"] in contents
            and by_id[e["target"]]["layer"] == "object"
        ):
            contents[e["source"]].append(e["target"])
    for room, objs in contents.items():
        for oid in objs:
            if by_id[oid]["label"] == category_class and room not in keep:
                by_id[oid]["label"] = FILLER_CLASS
        if room in keep and objs and not any(by_id[o]["label"] == category_class for o in objs):
            by_id[objs[0]]["label"] = category_class
    return graph


def _write(path: Path, body: Mapping[str, Any]) -> Path:
    path.write_text(json.dumps(body), encoding="utf-8")
    return path


def _model_path(workdir: Path) -> tuple[Path, str]:
    """The shipped checkpoint, or a random-weight one written under `workdir`."""
    if DEFAULT_CHECKPOINT.is_file():
        return DEFAULT_CHECKPOINT, "checkpoint"
    from model.nn.checkpoint import save_checkpoint
    from model.nn.config import ModelConfig
    from model.taxonomy.taxonomy import load_taxonomy

    tax = load_taxonomy()
    cfg = ModelConfig(num_labels=len(tax.input_labels), num_outputs=tax.num_outputs)
    path = save_checkpoint(workdir / "random.pt", random_network(cfg), tax, name="bench-random")
    return path, "random (no shipped checkpoint)"


def _latency_ms(result: Mapping[str, Any]) -> tuple[float, float, int]:
    lat = [x * 1e3 for x in result["latencies_s"]]
    if not lat:
        raise BenchServerError(f"no successful request: {dict(result)!r}")
    return percentile(lat, 50), percentile(lat, 99), len(lat)


def _check_plan(port: int, body_file: Path) -> int:
    """Rooms in the plan's room order (sanity check that the payload has 8 candidate rooms)."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    try:
        conn.request(
            "POST",
            "/plan",
            body=body_file.read_bytes(),
            headers={"Content-Type": "application/json"},
        )
        resp = conn.getresponse()
        data = resp.read()
    finally:
        conn.close()
    if resp.status != 200:
        raise BenchServerError(f"/plan returned {resp.status}: {data[:500]!r}")
    return len(json.loads(data)["room_order"])


GOALS = {
    "aff200": "p50 <= 4 ms, p99 <= 10 ms",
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
    "plan200": f"/plan over HTTP, 200 nodes, {PLAN_ROOMS} candidate rooms",
    "aff10k": "/affordance over HTTP, 10,000 nodes",
    "ratio200": "/affordance p50 vs one 9-layer GCNConv forward (width 128), 200 nodes",
    "ratio10k": "/affordance p50 vs one 9-layer GCNConv forward (width 128), 10,000 nodes",
    "throughput": "/affordance throughput, 200 nodes, 8 concurrent clients",
    "rss": "serving process peak RSS after the load",
    "cold": "cold start (process start to /readyz 200)",
}


def _ratio_row(
    key: str, srv: Server, body_file: Path, graph: Mapping[str, Any], rounds: int, per_round: int
) -> Row:
    """The /affordance p50 over one reference GCN forward's median on the same graph.

    Both are measured in alternating rounds (`per_round` requests, then as many forwards, up to
    10), so that drift on a shared machine hits both sides alike.
    """
    from bench.reference_gcn import prepare

    forward, info = prepare(graph)
    forward()  # warm-up
    latencies: list[float] = []
    forwards: list[float] = []
    for _ in range(rounds):
        r = load(srv.port, "/affordance", body_file, requests=per_round, warmup=1, budget_s=20)
        latencies += [x * 1e3 for x in r["latencies_s"]]
        for _ in range(min(per_round, 10)):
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


def run(
    cold_starts: int = 3,
    env: Mapping[str, str] | None = None,
    launcher: Sequence[str] = SERVICE_CLI,
) -> list[Row]:
    """Every HTTP row, in the issue's order; skipped rows say why (e.g. no service yet)."""
    if not (REPO_ROOT / "service" / "api" / "app.py").is_file():
        return [skipped(WHAT[k], GOALS[k], "service/api/app.py not present") for k in GOALS]
    with tempfile.TemporaryDirectory(prefix="ceci-bench-") as tmp:
        work = Path(tmp)
        try:
            return _run(work, cold_starts, env, launcher)
        except (BenchServerError, subprocess.TimeoutExpired, OSError) as exc:
            why = f"server error: {str(exc).splitlines()[0][:200]}"
            rows = [skipped(WHAT[k], GOALS[k], why) for k in GOALS]
            rows[0].details["error"] = str(exc)[-3000:]
            return rows


def _run(
    work: Path, cold_starts: int, env: Mapping[str, str] | None, launcher: Sequence[str]
) -> list[Row]:
    model_path, source = _model_path(work)
    small = building_json(200, seed=1)
    big = building_json(10_000, seed=1)
    aff_small = _write(work / "aff200.json", {"graph": small})
    aff_big = _write(work / "aff10k.json", {"graph": big})
    plan_small = _write(
        work / "plan200.json",
        {
            "graph": plan_graph(200),
            "task": {"category": PLAN_CATEGORY[0], "affordance": PLAN_CATEGORY[1]},
            "start": {"node": "room_0"},
        },
    )
    common = {"weights": source, "env": dict(env or {}), "launcher": list(launcher)}
    rows: list[Row] = []
    colds: list[float] = []
    with serve(model_path, work, env, launcher) as srv:
        colds.append(srv.cold_start_s)
        r = _load(srv, "/affordance", aff_small, requests=400, warmup=20, budget_s=10)
        p50, p99, n = _latency_ms(r)
        rows.append(
            Row(
                WHAT["aff200"],
                GOALS["aff200"],
                f"p50 {p50:.2f} ms, p99 {p99:.2f} ms",
                p50 <= 4.0 and p99 <= 10.0 and r["errors"] == 0,
                {
                    "p50_ms": p50,
                    "p99_ms": p99,
                    "requests": n,
                    "errors": r["errors"],
                    "nodes": len(small["nodes"]),
                    "server_cpu_ms_per_request": r["server_cpu_ms_per_request"],
                    **common,
                },
            )
        )
        plan_rooms = _check_plan(srv.port, plan_small)
        r = _load(srv, "/plan", plan_small, requests=300, warmup=20, budget_s=10)
        p50, p99, n = _latency_ms(r)
        rows.append(
            Row(
                WHAT["plan200"],
                GOALS["plan200"],
                f"p50 {p50:.2f} ms (p99 {p99:.2f} ms)",
                p50 <= 6.0 and r["errors"] == 0,
                {
                    "p50_ms": p50,
                    "p99_ms": p99,
                    "requests": n,
                    "errors": r["errors"],
                    "room_order_len": plan_rooms,
                    "server_cpu_ms_per_request": r["server_cpu_ms_per_request"],
                    **common,
                },
            )
        )
        r = _load(srv, "/affordance", aff_big, requests=30, warmup=2, budget_s=15)
        p50, p99, n = _latency_ms(r)
        rows.append(
            Row(
                WHAT["aff10k"],
                GOALS["aff10k"],
                f"p50 {p50:.1f} ms (p99 {p99:.1f} ms)",
                p50 <= 60.0 and r["errors"] == 0,
                {
                    "p50_ms": p50,
                    "p99_ms": p99,
                    "requests": n,
                    "errors": r["errors"],
                    "nodes": len(big["nodes"]),
                    "body_bytes": aff_big.stat().st_size,
                    "server_cpu_ms_per_request": r["server_cpu_ms_per_request"],
                    **common,
                },
            )
        )
        rows.append(_ratio_row("ratio200", srv, aff_small, small, rounds=6, per_round=50))
        rows.append(_ratio_row("ratio10k", srv, aff_big, big, rounds=3, per_round=6))
        r = _load(srv, "/affordance", aff_small, requests=4000, concurrency=8, warmup=5, budget_s=8)
        ok = int(r["statuses"].get("200", 0))
        rps = len(r["latencies_s"]) / r["wall_s"]
        rows.append(
            Row(
                WHAT["throughput"],
                GOALS["throughput"],
                f"{rps:.0f} req/s, {r['errors']} errors",
                rps >= 300 and r["errors"] == 0,
                {
                    "req_per_s": rps,
                    "requests": len(r["latencies_s"]),
                    "ok": ok,
                    "errors": r["errors"],
                    "statuses": r["statuses"],
                    "wall_s": r["wall_s"],
                    "p50_ms": percentile([x * 1e3 for x in r["latencies_s"]], 50),
                    "server_cpu_ms_per_request": r["server_cpu_ms_per_request"],
                    **common,
                },
            )
        )
        hwm, rss = srv.vm_hwm_mb(), srv.vm_rss_mb()
        rows.append(
            Row(
                WHAT["rss"],
                GOALS["rss"],
                f"{hwm:.0f} MB",
                hwm <= 450,
                {"vm_hwm_mb": hwm, "vm_rss_mb": rss, **common},
            )
        )
    for _ in range(max(0, cold_starts - 1)):
        with serve(model_path, work, env, launcher) as srv:
            colds.append(srv.cold_start_s)
    cold = sorted(colds)[len(colds) // 2]
    rows.append(
        Row(
            WHAT["cold"],
            GOALS["cold"],
            f"{cold:.2f} s (median of {len(colds)}, max {max(colds):.2f} s)",
            cold <= 4.0,
            {"median_s": cold, "runs_s": colds, **common},
        )
    )
    return rows


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(description="Run the HTTP benchmarks and print their rows.")
    p.add_argument("--threads", type=int, default=None, help="CECI_TORCH_THREADS for the server")
    p.add_argument("--cold-starts", type=int, default=3)
    p.add_argument(
        "--launcher",
        default=None,
        metavar="SCRIPT",
        help="run this script instead of `-m service.cli.main` (it must call service.cli.main.main)",
    )
    args = p.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads or 1)  # the reference GCN's threads, as the server's
    env = {"CECI_TORCH_THREADS": str(args.threads)} if args.threads else None
    launcher = (args.launcher,) if args.launcher else SERVICE_CLI
    for row in run(args.cold_starts, env, launcher):
        print(f"{row.what}: {row.measured} (goal {row.goal}, met={row.met})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
