"""GET /viewer: a browser page (`service/api/static/`) that draws estimates and plans by calling
the API; `POST /viewer/graph` reads a graph as the API does. The page's own files are public."""

from __future__ import annotations

import json
import os
import re
import stat
from functools import lru_cache
from pathlib import Path
from typing import Any

from fastapi import APIRouter, FastAPI, HTTPException, Request, Response
from starlette.staticfiles import StaticFiles

from model.graph.types import GraphLimits
from model.interop import formats
from service.api.compute import mark_work, run_job
from service.api.deps import SettingsDep
from service.api.json_body import StrictJsonRoute
from service.api.json_response import json_response
from service.api.metrics import record_graph_nodes
from service.api.schemas.requests import AffordanceRequest
from service.pipeline import parse_graph

STATIC_DIR = Path(__file__).resolve().parent.parent / "static"
PAGE_PATH = "/viewer"
STATIC_PREFIX = "/viewer/static"
# Paths open without the token: the page and its static files (no data in them).
PUBLIC_PATHS = frozenset({PAGE_PATH})
PUBLIC_PREFIXES = (STATIC_PREFIX + "/",)
# The CSP, nosniff and referrer policy of every HTML page: `middleware/security_headers.py`.
PAGE_HEADERS = {"Cache-Control": "no-cache"}
_EXAMPLE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.\-]{0,99}")

router = APIRouter(tags=["viewer"], include_in_schema=False)
graph_router = APIRouter(tags=["viewer"], include_in_schema=False, route_class=StrictJsonRoute)


def install(app: FastAPI, max_body_bytes: int) -> list[APIRouter]:
    """Add the page, its static files, the examples and the graph reader; returns the routers."""
    app.include_router(router)
    app.include_router(graph_router, max_body_size=max_body_bytes)
    app.mount(STATIC_PREFIX, StaticFiles(directory=STATIC_DIR), name="viewer-static")
    return [router, graph_router]


_TOKEN_MARK = b'data-token-required="false"'


@lru_cache(maxsize=2)
def _page(token_required: bool) -> bytes:
    """index.html; with a token, marked so that the page asks for it before any fetch."""
    page = (STATIC_DIR / "index.html").read_bytes()
    return page.replace(_TOKEN_MARK, b'data-token-required="true"') if token_required else page


def read_example(folder: Path, name: str) -> bytes | None:
    """The bytes of example `name` (`folder/name.json`), when it is a regular file that lies in
    `folder` once links are resolved (a link out of the folder is refused); else None."""
    if not _EXAMPLE_NAME.fullmatch(name):
        return None
    try:
        root = folder.resolve(strict=True)
        path = (folder / f"{name}.json").resolve(strict=True)
        if path.parent != root:
            return None
        fd = os.open(
            path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
        )
    except OSError:
        return None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):  # no FIFO, device or folder
            return None
        with os.fdopen(fd, "rb", closefd=False) as f:
            return f.read()
    except OSError:
        return None
    finally:
        os.close(fd)


def list_examples(folder: Path) -> list[dict[str, Any]]:
    """`[{"name", "format", "nodes"}]` for each readable `*.json` graph in `folder`, by name."""
    out: list[dict[str, Any]] = []
    if not folder.is_dir():
        return out
    for path in sorted(folder.glob("*.json")):
        raw = read_example(folder, path.stem)
        if raw is None:
            continue
        try:
            data = json.loads(raw)
        except ValueError:
            continue
        nodes = data.get("nodes") if isinstance(data, dict) else None
        if not isinstance(nodes, list):
            continue
        out.append({"name": path.stem, "format": formats.detect(data).name, "nodes": len(nodes)})
    return out


@router.get(PAGE_PATH)
async def viewer_page(settings: SettingsDep) -> Response:
    """The viewer page."""
    page = _page(settings.api_token is not None)
    return Response(page, media_type="text/html; charset=utf-8", headers=PAGE_HEADERS)


@router.get(PAGE_PATH + "/examples")
async def examples(settings: SettingsDep) -> dict[str, Any]:
    """The example graphs the page can load (behind the token, like the API)."""
    return {"examples": list_examples(settings.viewer_examples_dir)}


@router.get(PAGE_PATH + "/examples/{name}")
async def example(name: str, settings: SettingsDep) -> Response:
    """One example graph, as stored."""
    raw = read_example(settings.viewer_examples_dir, name)
    if raw is None:
        raise HTTPException(404, f"no example graph {name!r}; GET /viewer/examples lists them")
    return Response(raw, media_type="application/json")


@graph_router.post(PAGE_PATH + "/graph")
async def read_graph(request: Request, body: AffordanceRequest, settings: SettingsDep) -> Response:
    """The graph as the API reads it (same limits and errors), in our JSON shape."""
    limits = GraphLimits.from_settings(settings)

    def job() -> dict[str, Any]:
        graph = parse_graph(body.graph, limits, body.labelspace, settings.label_spaces)
        record_graph_nodes(request, len(graph.nodes))
        return {"graph": graph.to_dict(), "warnings": list(graph.warnings)}

    mark_work(request, body)
    return json_response(await run_job(request, job))
