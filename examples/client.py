"""A small typed client for the ceci-planner sidecar, on the standard library alone (urllib).

    ceci = CeciClient("http://127.0.0.1:8000", token=None)
    plan = ceci.plan(graph, "fetch a chair to drag", "corridor", max_targets=3)

A 503 (the service sheds load, or is starting) is retried after its `Retry-After`, with
jittered exponential back-off, within a bounded total wait (`RetryPolicy`); other errors are
not retried. From the shell: `python examples/client.py GRAPH.json TASK --start ROOM [--url URL]`
prints the plan, or exits 1 with a one-line reason. See docs/clients.md.
"""

from __future__ import annotations

import argparse
import email.utils
import json
import os
import random
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

JsonObject = dict[str, Any]
Start = str | Sequence[float] | Mapping[str, Any]
Task = str | tuple[str, str] | Mapping[str, str]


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
    """One object's affordance distribution; `extra` holds any further fields."""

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
    """One room of the visit order; `path` is the nodes travelled from the previous stop."""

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
        self.retry_after_s: float | None = None  # the answer's `Retry-After`, in seconds
        self.understood: JsonObject | None = body.get("understood")
        detail = "; ".join(str(p) for p in problems) or "no detail"
        super().__init__(f"HTTP {status}: {detail}")


class ServiceBusy(RequestRejected):
    """The service kept answering 503 until the retry policy's total wait ran out."""

    def __init__(self, last: RequestRejected, attempts: int, waited_s: float):
        self.attempts = attempts
        self.waited_s = waited_s
        super().__init__(last.status, last.problems, last.body, last.request_id)
        self.args = (f"gave up after {attempts} attempts and {waited_s:.1f} s of waiting: {last}",)


@dataclass(frozen=True)
class RetryPolicy:
    """How 503 answers are retried: after `Retry-After` (at least) and an exponential back-off
    from `base_delay_s` up to `max_delay_s`, both stretched by up to `jitter` at random, for at
    most `max_attempts` attempts and `max_wait_s` seconds of waiting in all. Other statuses are
    never retried (a 4xx will not change)."""

    max_attempts: int = 5
    max_wait_s: float = 10.0
    base_delay_s: float = 0.25
    max_delay_s: float = 4.0
    jitter: float = 0.25
    retry_statuses: frozenset[int] = frozenset({503})

    def delay(self, retry: int, retry_after_s: float | None, rng: random.Random) -> float:
        """Seconds to wait before retry number `retry` (1, 2, ...)."""
        backoff = min(self.max_delay_s, self.base_delay_s * 2 ** (retry - 1))
        return max(backoff, retry_after_s or 0.0) * (1.0 + self.jitter * rng.random())


NO_RETRY = RetryPolicy(max_attempts=1)


def retry_after_s(value: str | None) -> float | None:
    """`Retry-After` in seconds: a number of seconds, or an HTTP date; None if absent or bad."""
    if not value:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    return max(0.0, when.timestamp() - time.time())


def _record(cls: Any, d: Mapping[str, Any]) -> Any:
    """`cls` from the JSON object `d`; the fields `cls` lacks go to its `extra`, if any."""
    names = {f.name for f in fields(cls)} - {"extra"}
    known = {k: v for k, v in d.items() if k in names}
    if "extra" in {f.name for f in fields(cls)}:
        known["extra"] = {k: v for k, v in d.items() if k not in names}
    return cls(**known)


def start_field(start: Start) -> JsonObject:
    """A room/place id → {"node": id}; three numbers or "x,y,z" → {"position": [x, y, z]}."""
    if isinstance(start, Mapping):
        return dict(start)
    if isinstance(start, str):
        parts = start.split(",")
        try:
            return {"position": [float(v) for v in parts]} if len(parts) == 3 else {"node": start}
        except ValueError:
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
    """Calls one ceci-planner service; thread-safe."""

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        token: str | None = None,
        timeout_s: float = 30.0,
        request_id: str | None = None,
        retry: RetryPolicy | None = None,
        on_retry: Callable[[int, float, RequestRejected], None] | None = None,
    ):
        """`retry`: how 503s are retried (default `RetryPolicy()`; `NO_RETRY` for none);
        `on_retry(retry, delay_s, error)` is called before each wait."""
        self.base_url = base_url.rstrip("/")
        self.token = token
        self.timeout_s = timeout_s
        self.request_id = request_id
        self.retry = retry if retry is not None else RetryPolicy()
        self.on_retry = on_retry
        self._rng = random.Random()

    def health(self) -> Health:
        """GET /healthz: the process is alive."""
        return Health(status=str(self._call("GET", "/healthz")["status"]))

    def ready(self) -> ModelInfo:
        """GET /readyz: the loaded model (RequestRejected 503 while it loads)."""
        return _record(ModelInfo, self._call("GET", "/readyz")["model"])

    def affordance(self, graph: Mapping[str, Any]) -> Estimates:
        """POST /affordance: every object's affordance distribution."""
        body = self._call("POST", "/affordance", {"graph": graph})
        return Estimates(
            [_record(ObjectEstimate, n) for n in body["nodes"]],
            _record(ModelInfo, body["model"]),
            list(body["warnings"]),
        )

    def plan(self, graph: Mapping[str, Any], task: Task, start: Start, **options: Any) -> Plan:
        """POST /plan. `options`: max_targets, min_probability, cost_weight, visited,
        excluded (see the API); unknown names are refused by the service (422)."""
        request: JsonObject = {"graph": graph, "task": task_field(task)}
        request["start"] = start_field(start)
        if options:
            request["options"] = {
                k: list(v) if isinstance(v, set | frozenset | tuple) else v
                for k, v in options.items()
            }
        body = self._call("POST", "/plan", request)
        lists = {"targets": Target, "room_order": RoomVisit, "unreachable": Unreachable}
        parsed = {k: [_record(cls, x) for x in body[k]] for k, cls in lists.items()}
        parsed["affordances"] = [_record(ObjectEstimate, n) for n in body["affordances"]]
        return _record(Plan, body | parsed | {"task": _record(TaskInfo, body["task"]), "raw": body})

    def _call(self, method: str, path: str, body: JsonObject | None = None) -> JsonObject:
        """One call, with 503s retried by `self.retry`. Raises ServiceBusy once it gives up."""
        policy, waited, attempt = self.retry, 0.0, 1
        while True:
            try:
                return self._call_once(method, path, body)
            except RequestRejected as exc:
                if exc.status not in policy.retry_statuses:
                    raise  # a 4xx, or a 500: retrying would not change it
                wait = policy.delay(attempt, exc.retry_after_s, self._rng)
                if attempt >= policy.max_attempts or waited + wait > policy.max_wait_s:
                    raise ServiceBusy(exc, attempt, waited) from None
                if self.on_retry is not None:
                    self.on_retry(attempt, wait, exc)
                time.sleep(wait)
                waited += wait
                attempt += 1

    def _call_once(self, method: str, path: str, body: JsonObject | None = None) -> JsonObject:
        url = self.base_url + path
        headers = {"Accept": "application/json"}
        headers |= {} if body is None else {"Content-Type": "application/json"}
        headers |= {"Authorization": f"Bearer {self.token}"} if self.token else {}
        headers |= {"X-Request-ID": self.request_id} if self.request_id else {}
        data = None if body is None else json.dumps(body, allow_nan=False).encode("utf-8")
        req = urllib.request.Request(url, data=data, headers=headers, method=method)
        try:
            with urllib.request.urlopen(req, timeout=self.timeout_s) as resp:
                payload = resp.read()
        except urllib.error.HTTPError as exc:
            payload = exc.read()
            try:
                err = json.loads(payload) if payload else {}
            except ValueError:
                err = None
            err = err if isinstance(err, dict) else {}
            problems = [
                Problem(list(i.get("loc", [])), str(i.get("msg", "")), str(i.get("type", "")))
                for i in err.get("detail", [])
                if isinstance(i, dict)
            ]
            if not problems:
                problems = [Problem([], payload.decode("utf-8", "replace")[:200] or exc.reason, "")]
            rejected = RequestRejected(exc.code, problems, err, exc.headers.get("X-Request-ID"))
            rejected.retry_after_s = retry_after_s(exc.headers.get("Retry-After"))
            raise rejected from None
        except (urllib.error.URLError, ConnectionError, TimeoutError) as exc:
            reason = getattr(exc, "reason", exc)
            raise ServiceUnavailable(
                f"cannot reach the ceci-planner service at {self.base_url} ({reason}); is "
                "`ceci serve` running there?"
            ) from None
        try:
            value = json.loads(payload)
        except ValueError:
            raise ServiceUnavailable(
                f"{url} did not answer with JSON: is it ceci-planner?"
            ) from None
        if not isinstance(value, dict):
            raise ServiceUnavailable(f"{url} answered {type(value).__name__}, not a JSON object")
        return value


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
    lines.append(f"expected cost {plan.expected_cost:.1f}, success {plan.success_probability:.2f}")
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
    url = os.environ.get("CECI_URL", "http://127.0.0.1:8000")
    parser.add_argument(
        "--url", default=url, help="service URL (default: $CECI_URL or %(default)s)"
    )
    token = os.environ.get("CECI_API_TOKEN")
    parser.add_argument("--token", default=token, help="bearer token (default: $CECI_API_TOKEN)")
    parser.add_argument(
        "--max-wait",
        type=float,
        default=RetryPolicy.max_wait_s,
        metavar="S",
        help="most seconds to wait in all for a busy service (503) (default: %(default)s)",
    )
    args = parser.parse_args(argv)

    try:
        graph = json.loads(args.graph.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        print(f"error: cannot read {args.graph}: {exc}", file=sys.stderr)
        return 1

    def say_retry(retry: int, delay_s: float, exc: RequestRejected) -> None:
        print(f"busy ({exc}); retry {retry} in {delay_s:.1f} s", file=sys.stderr)

    client = CeciClient(
        args.url,
        token=args.token,
        request_id="example-client",
        retry=RetryPolicy(max_wait_s=args.max_wait),
        on_retry=say_retry,
    )
    options = {} if args.max_targets is None else {"max_targets": args.max_targets}
    try:
        plan = client.plan(graph, parse_task(args.task), args.start, **options)
    except CeciError as exc:
        print(f"error: {exc}", file=sys.stderr)
        if isinstance(exc, RequestRejected) and exc.supported:
            print(format_supported(exc.supported), file=sys.stderr)
        return 1
    print(format_plan(plan))
    return 0


if __name__ == "__main__":
    sys.exit(main())
