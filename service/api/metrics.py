"""Prometheus metrics of the service (the official `prometheus-client`), scraped at GET /metrics.

One `Metrics` per app, with its own registry (never the process-global one, so that apps built
side by side, as in the tests, do not share numbers):

- `ceci_http_requests_total{method,route,status}` and
  `ceci_http_request_duration_seconds{method,route,status}` (histogram), counted by
  `MetricsMiddleware` for every HTTP request, the 401s, 503s, 504s and 500s included. `route`
  is the route's template (`/plan`, `/viewer/static`), never the raw path; a path that matches
  no route is `<unmatched>`. Methods other than the standard ones are `OTHER`.
- `ceci_requests_running`, `ceci_requests_waiting` (gauges), `ceci_requests_shed_total{reason}`
  (503 from load shedding: `queue_full`, `queue_timeout`) and `ceci_requests_timed_out_total`
  (504): read at scrape time from the `LoadCounters` that the shedding and time-limit
  middleware keep.
- `ceci_graph_nodes{route}` (histogram): nodes of each graph that was parsed.
- `ceci_model_info{name,version,sha256}` (once the model is loaded) and
  `ceci_service_info{version}`.
- `process_*` from prometheus-client's process collector: resident memory
  (`process_resident_memory_bytes`), CPU seconds, open files, start time.

With `CECI_WORKERS` > 1 each worker process keeps its own numbers and a scrape is answered by
whichever worker accepts the connection (see the README).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from prometheus_client import CollectorRegistry, Counter, Histogram, ProcessCollector
from prometheus_client.core import (
    CounterMetricFamily,
    GaugeMetricFamily,
    InfoMetricFamily,
    Metric,
)
from prometheus_client.exposition import choose_encoder
from starlette.requests import Request
from starlette.routing import BaseRoute, Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from model.nn.predictor import ModelInfo
from service.api.middleware.load_counters import LoadCounters

UNMATCHED_ROUTE = "<unmatched>"
METHODS = frozenset({"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"})
# Seconds: from a cached /healthz (~0.2 ms) to the default 30 s time limit.
LATENCY_BUCKETS = (
    0.0005,
    0.001,
    0.0025,
    0.005,
    0.01,
    0.025,
    0.05,
    0.1,
    0.25,
    0.5,
    1.0,
    2.5,
    5.0,
    10.0,
    30.0,
)
# Nodes: up to the default CECI_MAX_NODES (20,000).
GRAPH_NODE_BUCKETS = (10, 30, 100, 300, 1_000, 3_000, 10_000, 20_000)


class _LoadCollector:
    """The middleware's `LoadCounters` as gauges and counters, read when scraped."""

    def __init__(self, counters: LoadCounters):
        self._counters = counters

    def describe(self) -> Iterable[Metric]:
        return self._families(LoadCounters())

    def collect(self) -> Iterable[Metric]:
        return self._families(self._counters)

    @staticmethod
    def _families(c: LoadCounters) -> list[Metric]:
        shed = CounterMetricFamily(
            "ceci_requests_shed",
            "Requests answered 503 by load shedding (CECI_MAX_CONCURRENCY, CECI_MAX_QUEUE), by "
            "reason: queue_full (refused at once), queue_timeout (no slot in time).",
            labels=["reason"],
        )
        shed.add_metric(["queue_full"], c.shed_queue_full)
        shed.add_metric(["queue_timeout"], c.shed_queue_timeout)
        return [
            GaugeMetricFamily(
                "ceci_requests_running",
                "Requests holding a concurrency slot now (at most CECI_MAX_CONCURRENCY).",
                value=c.running,
            ),
            GaugeMetricFamily(
                "ceci_requests_waiting",
                "Requests waiting for a concurrency slot now (at most CECI_MAX_QUEUE).",
                value=c.waiting,
            ),
            shed,
            CounterMetricFamily(
                "ceci_requests_timed_out",
                "Requests answered 504 after CECI_REQUEST_TIMEOUT_S.",
                value=c.timed_out,
            ),
        ]


class _InfoCollector:
    """The loaded model's name, version and sha256, and the service version."""

    def __init__(self, model: Callable[[], ModelInfo | None], version: str):
        self._model = model
        self._version = version

    def describe(self) -> Iterable[Metric]:
        return [
            InfoMetricFamily("ceci_model", "The loaded CECI checkpoint."),
            InfoMetricFamily("ceci_service", "The ceci-planner package."),
        ]

    def collect(self) -> Iterable[Metric]:
        service = InfoMetricFamily("ceci_service", "The ceci-planner package.")
        service.add_metric([], {"version": self._version})
        out: list[Metric] = [service]
        info = self._model()
        if info is not None:
            model = InfoMetricFamily("ceci_model", "The loaded CECI checkpoint.")
            model.add_metric(
                [], {"name": info.name, "version": info.version, "sha256": info.sha256}
            )
            out.append(model)
        return out


class Metrics:
    """The registry of one app and the instruments the middleware and routes update."""

    def __init__(self, counters: LoadCounters, model: Callable[[], ModelInfo | None], version: str):
        self.registry = CollectorRegistry(auto_describe=True)
        self.requests = Counter(
            "ceci_http_requests",
            "HTTP requests answered, by method, route template and status.",
            ["method", "route", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "ceci_http_request_duration_seconds",
            "Time from a request's arrival to the end of its response, by method, route "
            "template and status.",
            ["method", "route", "status"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.graph_nodes = Histogram(
            "ceci_graph_nodes",
            "Nodes of each scene graph parsed, by route.",
            ["route"],
            buckets=GRAPH_NODE_BUCKETS,
            registry=self.registry,
        )
        self.registry.register(_LoadCollector(counters))
        self.registry.register(_InfoCollector(model, version))
        ProcessCollector(registry=self.registry)
        # (method, route, status) → (counter, histogram) children: `labels()` takes a lock and
        # builds a key on every call; a request pays one dict lookup instead.
        self._children: dict[tuple[str, str, int], tuple[Any, Any]] = {}
        # The app's routes (plain Starlette/FastAPI routes and mounts, as `create_app` lists
        # them), to name a request answered before routing (401, 503) by its template.
        self.routes: Sequence[BaseRoute] = ()

    def observe_request(self, method: str, route: str, status: int, seconds: float) -> None:
        key = (method, route, status)
        children = self._children.get(key)
        if children is None:
            labels = (method, route, str(status))
            children = (self.requests.labels(*labels), self.latency.labels(*labels))
            self._children[key] = children
        children[0].inc()
        children[1].observe(seconds)

    def exposition(self, accept: str | None) -> tuple[bytes, str]:
        """The scrape body in the format `accept` asks for (Prometheus text or OpenMetrics)."""
        encode, content_type = choose_encoder(accept or "")
        return encode(self.registry), content_type


def route_template(scope: Scope, routes: Sequence[BaseRoute]) -> str:
    """The template of the route that handled `scope`, else of the first that matches its path
    (a request answered before routing: 401, 503), else `UNMATCHED_ROUTE`."""
    route = scope.get("route")
    path = getattr(route, "path", None)
    if isinstance(path, str):
        return path
    partial: str | None = None
    for candidate in routes:
        match, _ = candidate.matches(scope)
        if match is Match.FULL:
            return str(getattr(candidate, "path", UNMATCHED_ROUTE))
        if match is Match.PARTIAL and partial is None:  # the path matches, the method not
            partial = str(getattr(candidate, "path", UNMATCHED_ROUTE))
    return partial if partial is not None else UNMATCHED_ROUTE


class MetricsMiddleware:
    """Count every HTTP request and time it until its response has been sent.

    Sits outside Starlette's 500 handler (see `service.api.app.CeciApp`), so that the 500s
    are counted too; an exception that escapes with no response started counts as a 500.
    """

    def __init__(self, app: ASGIApp, metrics: Metrics):
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = time.perf_counter()
        status = 500

        async def watched_send(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, watched_send)
        finally:
            method = scope.get("method", "GET")
            self.metrics.observe_request(
                method if method in METHODS else "OTHER",
                route_template(scope, self.metrics.routes),
                status,
                time.perf_counter() - started,
            )


def record_graph_nodes(request: Request, nodes: int) -> None:
    """Count one parsed graph of `nodes` nodes (no-op when metrics are off)."""
    metrics: Metrics | None = getattr(request.app.state, "metrics", None)
    if metrics is not None:
        metrics.graph_nodes.labels(route_template(request.scope, ())).observe(nodes)
