"""`ceci serve`: run the HTTP sidecar with uvicorn, in this process or in `CECI_WORKERS` worker
processes that read their settings from the `CECI_*` environment. SIGTERM drains and exits 0.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
from types import FrameType
from typing import TYPE_CHECKING, Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.cli.common import CliError, fail

if TYPE_CHECKING:
    from service.api.config import Settings

WORKER_APP = "service.cli.serve:worker_app"

EPILOG = """\
Example:
  ceci serve                        # 127.0.0.1:8000, the shipped model
  ceci serve --host 0.0.0.0 --port 9000
  CECI_MODEL_PATH=runs/ceci.pt CECI_API_TOKEN=$(cat token.txt) ceci serve --workers 2

Flags override the CECI_* environment variables (see docs/configuration.md).
"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "serve",
        help="run the HTTP service",
        description="Serve POST /affordance, POST /plan, /healthz, /readyz and /taxonomy.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    for flag, kind, metavar, text in (
        ("--host", str, None, "interface to bind (default: $CECI_HOST or 127.0.0.1)"),
        ("--port", int, None, "TCP port (default: $CECI_PORT or 8000)"),
        ("--model-path", str, "PT", "checkpoint (default: $CECI_MODEL_PATH or the shipped one)"),
        ("--workers", int, "N", "worker processes (default: $CECI_WORKERS or 1)"),
        ("--log-level", str, None, "critical|error|warning|info|debug (default: info)"),
    ):
        p.add_argument(flag, type=kind, default=None, metavar=metavar, help=text)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from service.api.config import Settings

    flags = ("host", "port", "model_path", "log_level", "workers")
    given = {k: getattr(args, k) for k in flags if getattr(args, k) is not None}
    try:
        settings = Settings(**given)
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        return fail("serve", CliError(f"invalid setting: {problems}"))
    if not settings.model_path.is_file():
        where = f"checkpoint {str(settings.model_path)!r} not found; set CECI_MODEL_PATH or "
        return fail(
            "serve", CliError(where + "--model-path to a checkpoint written by `ceci train`")
        )

    import uvicorn

    if settings.workers > 1:
        return _run_workers(settings, given)

    from service.api.app import create_app
    from service.api.http_protocol import configured

    config = uvicorn.Config(
        _without_startup_traceback(create_app(settings)),
        lifespan="on",
        workers=1,
        http=configured(settings.header_timeout_s, settings.max_header_bytes),
        **_server_options(settings),
    )
    server = uvicorn.Server(config)
    _absorb_reraised_signals()
    try:
        server.run()
    except SystemExit as exc:  # uvicorn exits 3 when start-up (lifespan or bind) fails
        if exc.code in (0, None):
            return 0
        return _startup_failed()
    return 0


def _startup_failed() -> int:
    """Exit 2: start-up fails on what the user gave (checkpoint, address, settings)."""
    return fail("serve", CliError("start-up failed (see the error above)"))


def _server_options(settings: Settings) -> dict[str, Any]:
    """The uvicorn options every worker count shares."""
    return {
        "host": settings.host,
        "port": settings.port,
        "log_level": settings.log_level,
        "access_log": False,  # the app logs one JSON line per request itself
        "timeout_graceful_shutdown": settings.shutdown_grace_s,
        "timeout_keep_alive": settings.keep_alive_s,
    }


def _run_workers(settings: Settings, given: dict[str, Any]) -> int:
    """Serve with `settings.workers` processes under uvicorn's supervisor."""
    import uvicorn
    from uvicorn.config import STARTUP_FAILURE
    from uvicorn.supervisors import Multiprocess

    for name, value in given.items():  # the flags reach the workers through their environment
        os.environ[f"CECI_{name.upper()}"] = str(value)
    from service.api.http_protocol import PROTOCOL_PATH

    config = uvicorn.Config(
        WORKER_APP,
        factory=True,
        lifespan="on",
        workers=settings.workers,
        http=PROTOCOL_PATH,  # imported by each worker, its limits read from CECI_*
        **_server_options(settings),
    )
    try:
        sock = config.bind_socket()
    except SystemExit:  # uvicorn logged why the address cannot be bound
        return _startup_failed()
    supervisor = Multiprocess(config, sockets=[sock])
    supervisor.run()  # returns on SIGTERM/SIGINT (workers drained) or when a worker fails to start
    if any(p.exitcode == STARTUP_FAILURE for p in supervisor.processes):
        return _startup_failed()
    return 0


def worker_app() -> ASGIApp:
    """The app of one worker process, its settings from the `CECI_*` environment."""
    from service.api.app import create_app
    from service.api.config import Settings

    return _exit_on_startup_failure(_without_startup_traceback(create_app(Settings())))


def _exit_on_startup_failure(app: ASGIApp) -> ASGIApp:
    """End a worker at once with STARTUP_FAILURE when its start-up fails, so that uvicorn's
    supervisor stops instead of restarting it."""
    from uvicorn.config import STARTUP_FAILURE

    async def wrapped(scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "lifespan":
            await app(scope, receive, send)
            return

        async def send_or_exit(message: Message) -> None:
            await send(message)
            if message["type"] == "lifespan.startup.failed":
                logging.shutdown()  # flush the reason the lifespan logged
                sys.stderr.flush()
                os._exit(STARTUP_FAILURE)

        await app(scope, receive, send_or_exit)

    return wrapped


def _absorb_reraised_signals() -> None:
    """Ignore the SIGTERM/SIGINT uvicorn re-raises after its graceful shutdown, so it exits 0."""

    def drained(signum: int, frame: FrameType | None) -> None:
        return None

    if threading.current_thread() is threading.main_thread():  # signals are main-thread only
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, drained)


def _without_startup_traceback(app: ASGIApp) -> ASGIApp:
    """Drop the traceback from the lifespan's start-up failure (its reason is logged already)."""

    async def wrapped(scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "lifespan":
            await app(scope, receive, send)
            return

        async def send_quiet(message: Message) -> None:
            if message["type"] == "lifespan.startup.failed":
                message = {**message, "message": ""}
            await send(message)

        await app(scope, receive, send_quiet)

    return wrapped
