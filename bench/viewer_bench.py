"""Viewer speed in the browser: page load to the first drawn plan, for the example graph and a
2,000-node building, measured by headless Chromium (Debian's package, via Playwright).

`python -m bench.viewer_bench [--repeats N]` starts `ceci serve` on a free loopback port with
CECI_VIEWER_EXAMPLES_DIR pointing at a temporary folder holding examples/office_floor.json and a
synthetic 2,000-node building (`bench.common.building_json`), then opens
`/viewer?example=NAME&start=ROOM&run=1` in a fresh tab `N` times per graph. The page loads its
files, the taxonomy and the example, reads the graph (POST /viewer/graph and /affordance), plans
(POST /plan) and draws; the figure is `performance.now()` when the plan is drawn, i.e. the time
since the navigation started, as the browser measures it. Medians over the repeats; the details
hold each API call's duration from the browser's resource timings.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

from bench.browser import browser_missing, open_browser
from bench.common import REPO_ROOT, Row, building_json, skipped
from bench.live_server import LiveServer

TASK = "fetch a chair to drag"
CASES = {
    # name: (what, goal in ms)
    "office_floor": ("viewer: page load to first drawn plan, example graph (27 nodes)", 1000.0),
    "building_2000": ("viewer: page load to first drawn plan, 2,000-node graph", 3000.0),
}
API_PATHS = ("/taxonomy", "/viewer/examples", "/viewer/graph", "/affordance", "/plan")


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


def measure(repeats: int = 5) -> dict[str, Any]:
    """Per graph: the median and every run's load-to-drawn time (ms)."""
    folder = Path(tempfile.mkdtemp(prefix="ceci-viewer-bench-"))
    try:
        starts = _examples(folder)
        env = {
            "CECI_VIEWER": "true",
            "CECI_VIEWER_EXAMPLES_DIR": str(folder),
            "CECI_LOG_LEVEL": "warning",
        }
        out: dict[str, Any] = {}
        with LiveServer(env=env) as server, open_browser() as context:
            for name, start in starts.items():
                url = f"{server.base_url}/viewer?example={name}&start={start}&task={TASK}&run=1"
                _one(context, url)  # warm-up: the server's first plan of this graph
                runs = [_one(context, url) for _ in range(repeats)]
                times = [r["drawn_ms"] for r in runs]
                out[name] = {
                    "median_ms": statistics.median(times),
                    "runs_ms": times,
                    "objects_drawn": runs[0]["nodes"],
                    "api_ms_last_run": runs[-1]["api_ms"],
                    "console_errors": sorted({e for r in runs for e in r["console_errors"]}),
                }
        return out
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def run(repeats: int = 5) -> list[Row]:
    """The bench rows; skipped, saying why, without a browser."""
    missing = browser_missing()
    if missing is not None:
        return [skipped(what, f"<= {ms:g} ms", missing) for what, ms in CASES.values()]
    res = measure(repeats)
    rows = []
    for name, (what, goal_ms) in CASES.items():
        r = res[name]
        ms = r["median_ms"]
        measured = f"{ms:.0f} ms (median of {len(r['runs_ms'])})"
        rows.append(
            Row(what, f"<= {goal_ms:g} ms", measured, ms <= goal_ms and not r["console_errors"], r)
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)
    missing = browser_missing()
    if missing is not None:
        print(f"skipped: {missing}")
        return 0
    json.dump(measure(args.repeats), sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
