"""Viewer speed in headless Chromium (Debian's package, driven by Playwright; never
`playwright install`): `performance.now()` when the plan is drawn for
`/viewer?example=NAME&run=1`, for examples/office_floor.json and a 2,000-node building served
by `ceci serve` from a temporary CECI_VIEWER_EXAMPLES_DIR; medians over fresh tabs. Also the
browser helpers of the viewer's browser test."""

from __future__ import annotations

import json
import os
import shutil
import statistics
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from bench.common import REPO_ROOT, Row, building_json, skipped
from bench.live_server import LiveServer

TASK = "fetch a chair to drag"
CASES = {
    # name: (what, goal in ms)
    "office_floor": ("viewer: page load to first drawn plan, example graph (27 nodes)", 1000.0),
    "building_2000": ("viewer: page load to first drawn plan, 2,000-node graph", 3000.0),
}
API_PATHS = ("/taxonomy", "/viewer/examples", "/viewer/graph", "/affordance", "/plan")


CHROMIUM_PATHS = ("/usr/bin/chromium", "/usr/bin/chromium-browser")
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def chromium_path() -> str | None:
    """`$CECI_CHROMIUM`, else the system's Chromium, else None."""
    given = os.environ.get("CECI_CHROMIUM")
    candidates = [given] if given else [*CHROMIUM_PATHS, shutil.which("chromium") or ""]
    return next((p for p in candidates if p and os.path.isfile(p) and os.access(p, os.X_OK)), None)


def browser_missing() -> str | None:
    """Why the browser cannot run here, or None."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the Python package playwright is not installed (it is a dev dependency)"
    if chromium_path() is None:
        return (
            "no Chromium found (/usr/bin/chromium): install Debian's package, "
            "`apt-get install -y chromium` (.ci/run does), or set CECI_CHROMIUM"
        )
    return None


@contextmanager
def open_browser() -> Iterator[Any]:
    """A Playwright context of the system's Chromium with a new empty profile, 1366 × 768."""
    from playwright.sync_api import ViewportSize, sync_playwright

    path = chromium_path()
    if path is None:
        raise RuntimeError(browser_missing() or "no Chromium")
    with (
        tempfile.TemporaryDirectory(prefix="ceci-chromium-", ignore_cleanup_errors=True) as profile,
        sync_playwright() as pw,
    ):
        context = pw.chromium.launch_persistent_context(
            profile,
            executable_path=path,
            headless=True,
            args=FLAGS,
            viewport=ViewportSize(width=1366, height=768),
        )
        try:
            yield context
        finally:
            context.close()


def _examples(folder: Path) -> dict[str, str]:
    """Write the graphs; {name: start room}."""
    shutil.copy(REPO_ROOT / "examples" / "office_floor.json", folder / "office_floor.json")
    big = building_json(2000, seed=3)
    (folder / "building_2000.json").write_text(json.dumps(big), encoding="utf-8")
    first_room = next(n["id"] for n in big["nodes"] if n["layer"] == "room")
    return {"office_floor": "corridor", "building_2000": first_room}


def _one(context: Any, url: str) -> dict[str, Any]:
    page = context.new_page()
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    try:
        page.goto(url)
        page.wait_for_selector(
            "body[data-state='drawn'], body[data-state='error']", state="attached", timeout=120_000
        )
        if page.get_attribute("body", "data-state") != "drawn":
            raise RuntimeError(f"the page did not draw: {page.inner_text('#message')[:300]}")
        info: dict[str, Any] = page.evaluate(
            """(paths) => ({
              drawn_ms: Number(document.body.dataset.drawnMs),
              nodes: document.querySelectorAll('#map .object').length,
              api_ms: Object.fromEntries(performance.getEntriesByType('resource')
                .filter(e => paths.some(p => new URL(e.name).pathname.startsWith(p)))
                .map(e => [new URL(e.name).pathname, e.duration])),
            })""",
            list(API_PATHS),
        )
        info["console_errors"] = errors
        return info
    finally:
        page.close()


def run(repeats: int = 5) -> list[Row]:
    """The bench rows (per graph: the median and every run's load-to-drawn time in ms, in the
    details); skipped, saying why, without a browser."""
    missing = browser_missing()
    if missing is not None:
        return [skipped(what, f"<= {ms:g} ms", missing) for what, ms in CASES.values()]
    rows = []
    with tempfile.TemporaryDirectory(prefix="ceci-viewer-bench-") as tmp:
        starts = _examples(Path(tmp))
        env = {"CECI_VIEWER": "true", "CECI_VIEWER_EXAMPLES_DIR": tmp, "CECI_LOG_LEVEL": "warning"}
        with LiveServer(env=env) as server, open_browser() as context:
            for name, start in starts.items():
                url = f"{server.base_url}/viewer?example={name}&start={start}&task={TASK}&run=1"
                _one(context, url)  # warm-up: the server's first plan of this graph
                runs = [_one(context, url) for _ in range(repeats)]
                times = [r["drawn_ms"] for r in runs]
                res = {
                    "median_ms": statistics.median(times),
                    "runs_ms": times,
                    "objects_drawn": runs[0]["nodes"],
                    "api_ms_last_run": runs[-1]["api_ms"],
                    "console_errors": sorted({e for r in runs for e in r["console_errors"]}),
                }
                what, goal_ms = CASES[name]
                measured = f"{res['median_ms']:.0f} ms (median of {repeats})"
                ok = res["median_ms"] <= goal_ms and not res["console_errors"]
                rows.append(Row(what, f"<= {goal_ms:g} ms", measured, ok, res))
    return rows
