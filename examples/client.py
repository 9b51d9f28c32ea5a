"""A small typed client for the ceci-planner sidecar, on the standard library alone (urllib).

    from client import CeciClient            # this file, examples/client.py

    ceci = CeciClient("http://127.0.0.1:8000", token=None)
    ceci.health()                                # Health(status='ok')
    plan = ceci.plan(graph, "fetch a chair to drag", "corridor", max_targets=3)
    plan.targets[0].id, plan.room_order[0].path  # 'chair_1', ['corridor', 'office']
    ceci.affordance(graph).nodes[0].affordances  # {'dragged': 0.97, ...}

From the shell (prints the plan; exit 1 with a one-line reason when refused or unreachable):

    ceci serve &                      # or: docker run -p 127.0.0.1:8000:8000 ceci-planner
    python examples/client.py examples/office_floor.json "fetch a chair to drag" --start corridor
    python examples/client.py examples/office_floor.json "a cup for hot tea" --start 0,0,0
    CECI_API_TOKEN=... python examples/client.py GRAPH.json TASK --start ROOM --url http://host:8000

Errors are typed: `ServiceUnavailable` (nothing answers at the URL: one line naming it) and
`RequestRejected` (the service said no: its status, each problem with where it is, and, for a
task it cannot parse, `supported`: {category: {affordance: [example phrases]}}).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import urllib.error
import urllib.request
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

JsonObject = dict[str, Any]
Start = str | Sequence[float] | Mapping[str, Any]
Task = str | tuple[str, str] | Mapping[str, str]


# ------------------------------------------------------------------------------ results
@dataclass(frozen=True)
class Health:
    status: str


@dataclass(frozen=True)
class ModelInfo:
    name: str
    version: str
    sha256: str


@dataclass(frozen=True)
class ObjectEstimate:
    """One object's affordance distribution; `extra` holds any further fields the service
    sends (e.g. `source`, `explanation`, `success`, on servers that have them)."""

    id: str
    label: str
    category: str
    affordances: dict[str, float]
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Estimates:
    """POST /affordance."""

    nodes: list[ObjectEstimate]
    model: ModelInfo
    warnings: list[str]


@dataclass(frozen=True)
class TaskInfo:
    category: str
    affordance: str
    text: str | None = None


@dataclass(frozen=True)
class Target:
    id: str
    room: str
    probability: float
    travel_cost: float
    score: float


@dataclass(frozen=True)
class RoomVisit:
    """One room of the visit order; `path` is the rooms and places travelled from the
    previous stop (empty from servers older than the field)."""

    room: str
    probability: float
    arrival_cost: float
    path: list[str] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Unreachable:
    id: str
    room: str | None
    reason: str


@dataclass(frozen=True)
class Plan:
    """POST /plan; `raw` is the JSON body as received."""

    task: TaskInfo
    targets: list[Target]
    room_order: list[RoomVisit]
    expected_cost: float
    success_probability: float
    method: str
    warnings: list[str]
    unreachable: list[Unreachable]
    affordances: list[ObjectEstimate]
    raw: JsonObject = field(repr=False, default_factory=dict)


# ------------------------------------------------------------------------------- errors
class CeciError(Exception):
    """Any failure of a call; the message is one line."""


class ServiceUnavailable(CeciError):
    """Nothing (or nothing usable) answers at the service URL."""


@dataclass(frozen=True)
class Problem:
    loc: list[str | int]
    msg: str
    type: str

    def __str__(self) -> str:
        where = ".".join(str(p) for p in self.loc)
        return f"{where}: {self.msg}" if where else self.msg


class RequestRejected(CeciError):
    """The service answered with an error status."""

    def __init__(
        self, status: int, problems: list[Problem], body: JsonObject, request_id: str | None
    ):
        self.status = status
        self.problems = problems
        self.body = body
        self.request_id = request_id
        self.supported: dict[str, dict[str, list[str]]] | None = body.get("supported")
        self.understood: JsonObject | None = body.get("understood")
        detail = "; ".join(str(p) for p in problems) or "no detail"
        super().__init__(f"HTTP {status}: {detail}")


# ------------------------------------------------------------------------------- client
def _estimate(d: Mapping[str, Any]) -> ObjectEstimate:
    known = {"id", "label", "category", "affordances"}
    return ObjectEstimate(
        id=str(d["id"]),
        label=str(d["label"]),
        category=str(d["category"]),
        affordances={str(k): float(v) for k, v in d["affordances"].items()},
        extra={k: v for k, v in d.items() if k not in known},
    )


def _visit(d: Mapping[str, Any]) -> RoomVisit:
    known = {"room", "probability", "arrival_cost", "path"}
    return RoomVisit(
        room=str(d["room"]),
        probability=float(d["probability"]),
        arrival_cost=float(d["arrival_cost"]),
        path=[str(n) for n in d.get("path", [])],
        extra={k: v for k, v in d.items() if k not in known},
    )


def start_field(start: Start) -> JsonObject:
    """A room/place id → {"node": id}; three numbers or "x,y,z" → {"position": [x, y, z]}."""
    if isinstance(start, Mapping):
        return dict(start)
    if isinstance(start, str):
        parts = start.split(",")
        if len(parts) == 3:
            try:
                return {"position": [float(v) for v in parts]}
            except ValueError:
                pass
        return {"node": start}
    return {"position": [float(v) for v in start]}


def task_field(task: Task) -> str | JsonObject:
    """Free text stays text; (category, affordance) becomes {"category", "affordance"}."""
    if isinstance(task, str):
        return task
    if isinstance(task, tuple):
        category, affordance = task
        return {"category": category, "affordance": affordance}
    return dict(task)


class CeciClient:
    """Calls one ceci-planner service. Thread-safe (no shared state beyond its settings)."""

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        token: str | None = None,
        timeout_s: float = 30.0,
        request_id: str | None = None,
    ):
        self.base_url = base_url.rstrip("/")
        self.token = token
        self.timeout_s = timeout_s
        self.request_id = request_id

    # -------------------------------------------------------------- calls
    def health(self) -> Health:
        """GET /healthz: the process is alive."""
        return Health(status=str(self._call("GET", "/healthz")["status"]))

    def ready(self) -> ModelInfo:
        """GET /readyz: the loaded model (RequestRejected 503 while it loads)."""
        return ModelInfo(**self._call("GET", "/readyz")["model"])

    def affordance(self, graph: Mapping[str, Any]) -> Estimates:
        """POST /affordance: every object's affordance distribution."""
        body = self._call("POST", "/affordance", {"graph": graph})
        return Estimates(
            nodes=[_estimate(n) for n in body["nodes"]],
            model=ModelInfo(**body["model"]),
            warnings=list(body["warnings"]),
        )

    def plan(self, graph: Mapping[str, Any], task: Task, start: Start, **options: Any) -> Plan:
        """POST /plan. `options`: max_targets, min_probability, cost_weight, visited,
        excluded (see the API); unknown names are refused by the service (422)."""
        request: JsonObject = {
            "graph": graph,
            "task": task_field(task),
            "start": start_field(start),
        }
        if options:
            request["options"] = {
                k: list(v) if isinstance(v, set | frozenset | tuple) else v
                for k, v in options.items()
            }
        body = self._call("POST", "/plan", request)
        t = body["task"]
        return Plan(
            task=TaskInfo(t["category"], t["affordance"], t.get("text")),
            targets=[
                Target(
                    str(x["id"]),
                    str(x["room"]),
                    float(x["probability"]),
                    float(x["travel_cost"]),
                    float(x["score"]),
                )
                for x in body["targets"]
            ],
            room_order=[_visit(v) for v in body["room_order"]],
            expected_cost=float(body["expected_cost"]),
            success_probability=float(body["success_probability"]),
            method=str(body["method"]),
            warnings=list(body["warnings"]),
            unreachable=[
                Unreachable(str(u["id"]), u.get("room"), str(u["reason"]))
                for u in body["unreachable"]
            ],
            affordances=[_estimate(n) for n in body["affordances"]],
            raw=body,
        )

    # -------------------------------------------------------------- transport
    def _call(self, method: str, path: str, body: JsonObject | None = None) -> JsonObject:
        url = self.base_url + path
        headers = {"Accept": "application/json"}
        data = None
        if body is not None:
            data = json.dumps(body, allow_nan=False).encode("utf-8")
            headers["Content-Type"] = "application/json"
        if self.token:
            headers["Authorization"] = f"Bearer {self.token}"
        if self.request_id:
            headers["X-Request-ID"] = self.request_id
        req = urllib.request.Request(url, data=data, headers=headers, method=method)
        try:
            with urllib.request.urlopen(req, timeout=self.timeout_s) as resp:
                return self._json(resp.read(), url)
        except urllib.error.HTTPError as exc:
            payload = exc.read()
            try:
                err = json.loads(payload) if payload else {}
            except ValueError:
                err = {}
            if not isinstance(err, dict):
                err = {}
            problems = [
                Problem(list(i.get("loc", [])), str(i.get("msg", "")), str(i.get("type", "")))
                for i in err.get("detail", [])
                if isinstance(i, dict)
            ]
            if not problems:
                problems = [Problem([], payload.decode("utf-8", "replace")[:200] or exc.reason, "")]
            raise RequestRejected(
                exc.code, problems, err, exc.headers.get("X-Request-ID")
            ) from None
        except (urllib.error.URLError, ConnectionError, TimeoutError) as exc:
            reason = getattr(exc, "reason", exc)
            raise ServiceUnavailable(
                f"cannot reach the ceci-planner service at {self.base_url} ({reason}); is "
                "`ceci serve` running there?"
            ) from None

    @staticmethod
    def _json(payload: bytes, url: str) -> JsonObject:
        try:
            value = json.loads(payload)
        except ValueError:
            raise ServiceUnavailable(
                f"{url} did not answer with JSON: is it a ceci-planner service?"
            ) from None
        if not isinstance(value, dict):
            raise ServiceUnavailable(f"{url} answered {type(value).__name__}, not a JSON object")
        return value


# ---------------------------------------------------------------------------------- CLI
def format_plan(plan: Plan) -> str:
    aff = plan.task.affordance
    lines = [f"task: {plan.task.category} → {aff}", "targets:"]
    for i, t in enumerate(plan.targets, 1):
        lines.append(
            f"  {i}. {t.id:<10} in {t.room:<14} p({aff})={t.probability:.2f}  "
            f"travel={t.travel_cost:.1f}  score={t.score:.3f}"
        )
    lines.append("room order:")
    for i, r in enumerate(plan.room_order, 1):
        via = f"  via {' → '.join(r.path)}" if len(r.path) > 1 else ""
        lines.append(
            f"  {i}. {r.room:<14} p={r.probability:.2f}  arrive at {r.arrival_cost:.1f}{via}"
        )
    lines.append(
        f"expected cost {plan.expected_cost:.1f}, success probability {plan.success_probability:.2f}"
    )
    lines += [f"warning: {w}" for w in plan.warnings]
    return "\n".join(lines)


def format_supported(supported: Mapping[str, Mapping[str, Sequence[str]]]) -> str:
    lines = ["supported tasks (CATEGORY:AFFORDANCE, then example phrases):"]
    for category, affordances in supported.items():
        for affordance, phrases in affordances.items():
            examples = "; ".join(f'"{p}"' for p in list(phrases)[:2])
            lines.append(f"  {category}:{affordance}  {examples}")
    return "\n".join(lines)


def parse_task(text: str) -> Task:
    head, sep, tail = text.partition(":")
    if sep and head and tail and " " not in text:
        return (head, tail)
    return text


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Ask a ceci-planner sidecar for a plan.")
    parser.add_argument("graph", type=Path, help="scene graph JSON file (ours or Spark-DSG)")
    parser.add_argument("task", help='free text, e.g. "fetch a chair to drag", or chair:dragged')
    parser.add_argument("--start", required=True, help="room id or x,y,z")
    parser.add_argument("--max-targets", type=int, default=None, metavar="N")
    parser.add_argument(
        "--url",
        default=os.environ.get("CECI_URL", "http://127.0.0.1:8000"),
        help="service base URL (default: $CECI_URL or %(default)s)",
    )
    parser.add_argument(
        "--token",
        default=os.environ.get("CECI_API_TOKEN"),
        help="bearer token (default: $CECI_API_TOKEN)",
    )
    args = parser.parse_args(argv)

    try:
        graph = json.loads(args.graph.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        print(f"error: cannot read {args.graph}: {exc}", file=sys.stderr)
        return 1
    client = CeciClient(args.url, token=args.token, request_id="example-client")
    options = {} if args.max_targets is None else {"max_targets": args.max_targets}
    try:
        plan = client.plan(graph, parse_task(args.task), args.start, **options)
    except RequestRejected as exc:
        print(f"error: {exc}", file=sys.stderr)
        if exc.supported:
            print(format_supported(exc.supported), file=sys.stderr)
        return 1
    except CeciError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(format_plan(plan))
    return 0


if __name__ == "__main__":
    sys.exit(main())
