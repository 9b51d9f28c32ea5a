"""`create_app(settings)`: the FastAPI sidecar. The model loads once, in the lifespan."""

from __future__ import annotations

import gc
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from importlib import metadata

import anyio
from fastapi import FastAPI
from starlette.concurrency import run_in_threadpool
from starlette.middleware.authentication import AuthenticationMiddleware
from starlette.routing import Mount, Route
from starlette.types import ASGIApp

from model.nn.checkpoint import CheckpointError
from model.nn.predictor import Predictor
from service.api import error_handlers
from service.api.config import Settings
from service.api.faults import FaultInjectingPredictor, parse_faults
from service.api.metrics import Metrics, MetricsMiddleware
from service.api.middleware.auth import PUBLIC_PATHS, BearerTokenBackend, refuse
from service.api.middleware.body import ReceiveBodyMiddleware
from service.api.middleware.concurrency_limit import UNLIMITED_PATHS, ConcurrencyLimitMiddleware
from service.api.middleware.hosts import HostPolicyMiddleware
from service.api.middleware.load_counters import LoadCounters
from service.api.middleware.request_log import RequestLogMiddleware, configure_logging
from service.api.middleware.security_headers import SecurityHeadersMiddleware
from service.api.middleware.timeouts import RequestTimeoutMiddleware
from service.api.routes import affordance, meta, plan, viewer
from service.api.routes import metrics as metrics_route
from service.pipeline import configure_labels, open_vocabulary_status

DESCRIPTION = (
    "Commonsense affordance estimation (CECI) and task planning on 3D scene graphs. "
    "POST a building → room → object graph to get per-object affordance distributions "
    "(`/affordance`) or a ranked list of target objects and a room visit order for a task "
    '(`/plan`). Errors are `{"detail": [{"loc", "msg", "type"}]}`. When the service runs with '
    "`CECI_API_TOKEN`, every route but `/healthz` needs `Authorization: Bearer <token>`."
)
TAGS = [
    {"name": "estimation", "description": "Affordance distributions from the CECI model."},
    {"name": "planning", "description": "Targets and room order for a task."},
    {"name": "meta", "description": "Liveness, readiness and the supported taxonomy."},
]


class StartupError(RuntimeError):
    """The service cannot start: the message says what to fix."""


class CeciApp(FastAPI):
    """FastAPI with the request log, then the metrics, then the header policy, outside
    Starlette's 500 handler (so the 500 is logged, counted and carries `X-Request-ID`)."""

    def build_middleware_stack(self) -> ASGIApp:
        stack: ASGIApp = SecurityHeadersMiddleware(super().build_middleware_stack())
        metrics: Metrics | None = getattr(self.state, "metrics", None)
        if metrics is not None:
            stack = MetricsMiddleware(stack, metrics)
        return RequestLogMiddleware(stack)


def _version() -> str:
    try:
        return metadata.version("ceci-planner")
    except metadata.PackageNotFoundError:
        return "0.0.0"


def load_predictor(settings: Settings) -> Predictor:
    """Load the checkpoint named by the settings. Raises StartupError naming the path."""
    if settings.torch_threads is not None:
        import torch

        torch.set_num_threads(settings.torch_threads)
    hint = (
        "Set CECI_MODEL_PATH (or `ceci serve --model-path`) to a checkpoint written by "
        "`ceci train`."
    )
    try:
        predictor = Predictor.from_checkpoint(settings.model_path)
    except CheckpointError as exc:
        raise StartupError(f"cannot load the model: {exc}. {hint}") from exc
    except Exception as exc:  # a loader bug or an unreadable file: still say which file
        raise StartupError(
            f"cannot load the model: checkpoint {str(settings.model_path)!r} could not be read "
            f"({type(exc).__name__}: {exc}). {hint}"
        ) from exc
    # Label evidence, open vocabulary (loaded now, not on the first unknown label), explanations.
    unavailable = configure_labels(predictor, settings)
    if unavailable is not None:  # said once here and in GET /readyz; the service still serves
        logging.getLogger("ceci.labels").warning(
            "open vocabulary unavailable, labels outside the raw mapping stay 'unknown': %s",
            unavailable,
        )
    for note in predictor.notes:  # what today's taxonomy adds that the model does not know
        logging.getLogger("ceci.model").warning(note)
    if settings.blas_threads is not None:  # every BLAS loaded by now (numpy, scipy): process-wide
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=settings.blas_threads, user_api="blas")
    return predictor


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the app. Nothing heavy happens until the lifespan starts."""
    cfg = settings if settings is not None else Settings()
    logger = configure_logging(cfg.log_level)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        try:
            app.state.predictor = await run_in_threadpool(load_predictor, cfg)
        except StartupError as exc:
            logger.error("startup failed", extra={"fields": {"error": str(exc)}})
            raise
        app.state.open_vocabulary_error = open_vocabulary_status(app.state.predictor)
        if cfg.fault_injection is not None:  # test-only, see service/api/faults.py
            faults = parse_faults(cfg.fault_injection)
            app.state.predictor = FaultInjectingPredictor(app.state.predictor, faults)
            logger.warning(
                "fault injection is on (test only)",
                extra={"fields": {"delay_s": faults.delay_s, "error": faults.error}},
            )
        # Move the long-lived start-up heap (torch, the model) out of the GC's reach: full
        # collections over it otherwise cost ~60 ms per 10,000-node request.
        gc.collect()
        gc.freeze()
        app.state.work_limiter = anyio.CapacityLimiter(cfg.work_threads)  # see compute.py
        info, path = app.state.predictor.info, str(cfg.model_path)
        fields = {"model": info.name, "version": info.version, "sha256": info.sha256, "path": path}
        logger.info("model loaded", extra={"fields": fields})
        yield
        app.state.predictor = None

    app = CeciApp(
        title="ceci-planner",
        version=_version(),
        description=DESCRIPTION,
        openapi_tags=TAGS,
        lifespan=lifespan,
        docs_url="/docs" if cfg.docs else None,
        redoc_url="/redoc" if cfg.docs else None,
        openapi_url="/openapi.json" if cfg.docs else None,
    )
    app.state.settings = cfg
    app.state.predictor = None
    counters = LoadCounters()  # kept by the shedding and time-limit middleware
    app.state.metrics = (
        Metrics(counters, lambda: getattr(app.state.predictor, "info", None), _version())
        if cfg.metrics
        else None
    )
    error_handlers.install(app)
    # The body limit (413 while the body streams in, FastAPI's) applies where a body is read.
    for router in (affordance.router, plan.router):
        app.include_router(router, max_body_size=cfg.max_body_bytes)
    app.include_router(meta.router)
    routers = [affordance.router, plan.router, meta.router]
    unlimited, public = set(UNLIMITED_PATHS), set(PUBLIC_PATHS)
    public_prefixes: tuple[str, ...] = ()
    if app.state.metrics is not None:
        app.include_router(metrics_route.router)
        routers.append(metrics_route.router)
        unlimited.add("/metrics")  # a scrape still answers while the server sheds load
    if cfg.viewer_enabled:
        routers += viewer.install(app, cfg.max_body_bytes)
        public |= viewer.PUBLIC_PATHS
        public_prefixes = viewer.PUBLIC_PREFIXES
    if app.state.metrics is not None:
        # Each included router's own routes, and the app's (docs, mounts): public objects whose
        # `matches` names a request that never reached routing.
        app.state.metrics.routes = [
            *(r for router in routers for r in router.routes),
            *(r for r in app.router.routes if isinstance(r, Route | Mount)),
        ]
    # Added last = outermost. Outside in: request id and log, metrics, header policy
    # (`CeciApp`; 503 on shutdown) → Starlette's 500 handler → Host policy (400) → 401 → the
    # body, received whole (408, 413; 499 when the client hangs up) → 503 shedding → 504 limit
    # → routes.
    app.add_middleware(RequestTimeoutMiddleware, timeout_s=cfg.request_timeout_s, counters=counters)
    app.add_middleware(
        ConcurrencyLimitMiddleware,
        max_concurrency=cfg.max_concurrency,
        max_queue=cfg.max_queue,
        queue_timeout_s=cfg.request_timeout_s,
        unlimited_paths=unlimited,
        counters=counters,
    )
    app.add_middleware(
        ReceiveBodyMiddleware,
        max_bytes=cfg.max_body_bytes,
        timeout_s=cfg.body_timeout_s,
        max_receiving=cfg.max_receiving,
    )
    if cfg.api_token is not None:
        backend = BearerTokenBackend(cfg.api_token.get_secret_value(), public, public_prefixes)
        app.add_middleware(AuthenticationMiddleware, backend=backend, on_error=refuse)
    app.add_middleware(HostPolicyMiddleware, allowed_hosts=cfg.trusted_hosts())
    return app
