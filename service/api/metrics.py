"""Prometheus metrics of one app, in its own registry, scraped at GET /metrics.

`route` is the route's template (`<unmatched>` for none), a non-standard method `OTHER`.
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
from service.api.middleware.asgi import final_status
from service.api.middleware.load_counters import LoadCounters

UNMATCHED_ROUTE = "<unmatched>"
METHODS = frozenset({"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"})
# Seconds: from a cached /healthz (~0.2 ms) to the default 30 s time limit.
LATENCY_BUCKETS = (5e-4, 1e-3, 2.5e-3, 5e-3, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30)
# Nodes: up to the default CECI_MAX_NODES (20,000).
GRAPH_NODE_BUCKETS = (10, 30, 100, 300, 1_000, 3_000, 10_000, 20_000)


class _LoadCollector:
    """The middleware's `LoadCounters` as gauges and counters, read when scraped."""

    def __init__(self, counters: LoadCounters):
        self._counters = counters

    def collect(self) -> Iterable[Metric]:
        c = self._counters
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
        # (method, route, status) → (counter, histogram) children: one dict lookup a request.
        self._children: dict[tuple[str, str, int], tuple[Any, Any]] = {}
        # The app's routes, to name a request answered before routing (401, 503).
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
    """The template of the route that handled `scope`, else of the first matching its path."""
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
    """Count and time every HTTP request until its response is sent (the 500s included; a
    client that hung up before any answer is a 499, not a 5xx)."""

    def __init__(self, app: ASGIApp, metrics: Metrics):
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = time.perf_counter()
        status: int | None = None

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
                final_status(scope, status),  # 500 for no answer, 499 if the client hung up
                time.perf_counter() - started,
            )


def record_graph_nodes(request: Request, nodes: int) -> None:
    """Count one parsed graph of `nodes` nodes (no-op when metrics are off)."""
    metrics: Metrics | None = getattr(request.app.state, "metrics", None)
    if metrics is not None:
        metrics.graph_nodes.labels(route_template(request.scope, ())).observe(nodes)
