"""The viewer in a real browser: Debian's headless Chromium, driven by Playwright, against a live
`ceci serve` on a free loopback port.

The page plans on an example; the targets, their colours and the route it draws (read from the
SVG's data attributes) must be the API's own answer for the same request, no two drawn labels may
overlap, the keyboard must reach the objects, and the console must stay free of errors. Skips,
saying why, where no browser is installed (.ci/run installs one).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from bench.live_server import LiveServer
from bench.viewer_bench import browser_missing, open_browser
from tests.service.support import REPO_ROOT

MISSING = browser_missing()
pytestmark = pytest.mark.skipif(MISSING is not None, reason=f"viewer browser test: {MISSING}")

EXAMPLES = REPO_ROOT / "examples"
TASK = "fetch a chair to drag"
SERVER_ENV = {"CECI_LOG_LEVEL": "warning", "CECI_VIEWER": "true"}
DRAWN = "body[data-state='drawn'], body[data-state='error']"


@pytest.fixture(scope="module")
def server() -> Iterator[LiveServer]:
    with LiveServer(env=SERVER_ENV) as live:
        yield live


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with open_browser() as context:
        yield context


class Page:
    """A browser tab that records console errors and uncaught exceptions."""

    def __init__(self, context: Any):
        self.page = context.new_page()
        self.errors: list[str] = []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda exc: self.errors.append(f"uncaught: {exc}"))

    def open(self, url: str) -> Any:
        self.page.goto(url)
        return self.page

    def drawn(self) -> None:
        self.page.wait_for_selector(DRAWN, state="attached", timeout=60_000)
        state = self.page.get_attribute("body", "data-state")
        assert state == "drawn", self.page.inner_text("#message")

    def close(self) -> None:
        self.page.close()


@pytest.fixture
def tab(browser: Any) -> Iterator[Page]:
    page = Page(browser)
    yield page
    errors = list(page.errors)
    page.close()
    assert errors == [], f"console errors: {errors}"


def api_plan(server: LiveServer, graph: dict[str, Any], start: str) -> dict[str, Any]:
    body = {"graph": graph, "task": TASK, "start": {"node": start}, "options": {"max_targets": 5}}
    resp = httpx.post(f"{server.base_url}/plan", json=body, timeout=60.0)
    assert resp.status_code == 200, resp.text
    plan: dict[str, Any] = resp.json()
    return plan


def drawn_plan(page: Any) -> dict[str, Any]:
    """What the page drew, read from the SVG and the lists."""
    result: dict[str, Any] = page.evaluate(
        """() => ({
          targets: [...document.querySelectorAll('#map .object.target')]
            .map(e => [Number(e.dataset.rank), e.dataset.nodeId])
            .sort((a, b) => a[0] - b[0]).map(x => x[1]),
          listed: [...document.querySelectorAll('#targets li')].map(e => e.dataset.nodeId),
          probs: Object.fromEntries([...document.querySelectorAll('#map .object.candidate')]
            .map(e => [e.dataset.nodeId, Number(e.dataset.p)])),
          legs: [...document.querySelectorAll('#map polyline.leg')]
            .map(e => ({room: e.dataset.room, nodes: JSON.parse(e.dataset.nodes),
                        points: e.getAttribute('points').trim().split(/\\s+/).length})),
          rooms: [...document.querySelectorAll('#rooms li')].map(e => e.dataset.room),
          labels: [...document.querySelectorAll('#map .placed rect')].map(r => {
            const b = r.getBBox(); return [b.x, b.y, b.width, b.height, r.parentNode.dataset.for];
          }),
          texts: [...document.querySelectorAll('#map .placed text')].map(t => t.textContent),
          start: (() => { const s = document.getElementById('start-mark');
            if (!s) return null; const b = s.getBBox(); return [b.x, b.y, b.width, b.height]; })(),
        })"""
    )
    return result


def overlaps(a: list[float], b: list[float]) -> bool:
    return a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]


def check_against_api(drawn: dict[str, Any], plan: dict[str, Any]) -> None:
    assert drawn["targets"] == [t["id"] for t in plan["targets"]]
    assert drawn["listed"] == drawn["targets"]
    aff = plan["task"]["affordance"]
    expected = {n["id"]: n["affordances"][aff] for n in plan["affordances"]}
    assert drawn["probs"].keys() == expected.keys()
    for oid, p in expected.items():
        assert drawn["probs"][oid] == pytest.approx(p, abs=1e-4)
    assert [leg["room"] for leg in drawn["legs"]] == [r["room"] for r in plan["room_order"]]
    assert [leg["nodes"] for leg in drawn["legs"]] == [r["path"] for r in plan["room_order"]]
    assert drawn["rooms"] == [r["room"] for r in plan["room_order"]]
    boxes = drawn["labels"]
    assert len(boxes) >= len(plan["targets"]) + len(plan["room_order"])  # labels were drawn
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            assert not overlaps(a, b), f"labels overlap: {a} {b}"
        if drawn["start"] is not None:
            assert not overlaps(a, drawn["start"]), f"the start marker covers label {a}"


def test_plan_on_the_example_is_drawn_as_the_api_answers(server: LiveServer, tab: Page) -> None:
    graph = json.loads((EXAMPLES / "office_floor.json").read_text("utf-8"))
    page = tab.open(
        f"{server.base_url}/viewer?example=office_floor&start=corridor&task={TASK}&run=1"
    )
    tab.drawn()
    plan = api_plan(server, graph, "corridor")
    drawn = drawn_plan(page)
    check_against_api(drawn, plan)
    # The route follows the travel paths: the leg into the kitchen passes the corridor (no
    # adjacent edge joins the kitchen to another room), so its line has three points.
    order = [r["room"] for r in plan["room_order"]]
    before_kitchen = order[order.index("kitchen") - 1]
    by_room = {leg["room"]: leg for leg in drawn["legs"]}
    assert by_room["kitchen"]["nodes"] == [before_kitchen, "corridor", "kitchen"]
    assert by_room["kitchen"]["points"] == 3
    # Rooms read "id · label"; arrival costs are drawn with their units.
    assert "office · open office" in drawn["texts"]
    first = plan["room_order"][0]
    assert f"visit 1: {first['arrival_cost']:.1f} m" in drawn["texts"]


def test_hover_and_keyboard_show_the_full_estimate(server: LiveServer, tab: Page) -> None:
    page = tab.open(f"{server.base_url}/viewer?example=office_floor&start=corridor&run=1")
    tab.drawn()
    first = page.get_attribute("#map .object[data-rank='1']", "data-node-id")
    page.hover("#map .object[data-rank='1']")
    details = page.inner_text("#details")
    assert first in details and "estimate" in details and "dragged" in details
    # Keyboard: focus the map, arrow to the first candidate (targets first), Enter pins it.
    page.focus("#map")
    page.keyboard.press("ArrowRight")
    focused = page.evaluate("() => document.activeElement.dataset.nodeId")
    assert focused == first
    page.keyboard.press("Enter")
    assert page.get_attribute(f"#targets li[data-node-id='{first}'] button", "aria-pressed") == (
        "true"
    )
    ring = page.evaluate(
        "() => getComputedStyle(document.activeElement.querySelector('circle.ring')).stroke"
    )
    assert ring == "rgb(26, 115, 232)"  # the visible focus ring
    # Every object can be chosen from a list, too.
    page.select_option("#object-select", "fridge_1")
    assert "fridge_1" in page.inner_text("#details")


def test_pasted_spark_dsg_graph(server: LiveServer, tab: Page) -> None:
    text = (EXAMPLES / "hydra_office_floor.json").read_text("utf-8")
    page = tab.open(f"{server.base_url}/viewer")
    page.wait_for_selector("body[data-state='graph']", state="attached", timeout=60_000)
    page.fill("#graph-text", text)
    page.click("#read-graph")
    page.wait_for_selector(
        "#graph-status:has-text('the pasted graph:')", state="attached", timeout=60_000
    )
    start = page.eval_on_selector("#start", "s => s.options[0].value")
    page.select_option("#start", start)
    page.click("#plan")
    tab.drawn()
    check_against_api(drawn_plan(page), api_plan(server, json.loads(text), start))


def test_task_errors_show_what_is_supported(server: LiveServer, browser: Any) -> None:
    page = Page(browser)
    try:
        p = page.open(f"{server.base_url}/viewer?example=office_floor")
        p.wait_for_selector("body[data-state='graph']", state="attached", timeout=60_000)
        p.fill("#task", "juggle the moon")
        p.click("#plan")
        p.wait_for_selector("body[data-state='error']", state="attached", timeout=60_000)
        message = p.inner_text("#message")
        assert "body.task" in message and "chair:dragged" in message
        # The refused request is the only console error: the browser's own line for the 422.
        assert all("422" in e for e in page.errors) and len(page.errors) == 1
    finally:
        page.close()


def test_with_a_token_the_page_asks_for_it_and_sends_it(tab: Page) -> None:
    with LiveServer(env={**SERVER_ENV, "CECI_API_TOKEN": "viewer-s3cret"}) as live:
        page = tab.open(f"{live.base_url}/viewer?example=office_floor&start=corridor&run=1")
        page.wait_for_selector("#message:not([hidden])", timeout=60_000)
        assert "API token" in page.inner_text("#message")
        page.fill("#token", "viewer-s3cret")
        page.press("#token", "Tab")  # `change`: the page loads the example and plans
        tab.drawn()
        assert page.locator("#map .object.target").count() == 5
