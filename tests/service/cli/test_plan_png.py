"""`ceci plan --png` drawing rules: labels never overlap each other (nor the start marker), the
important ones are all there, rooms read "id · label" (a Matterport room's region label, not
"room"), the route follows the travel paths, and the axes are in metres."""

from __future__ import annotations

import json
import subprocess
import sys
from itertools import combinations
from pathlib import Path
from typing import Any

import pytest
from matplotlib.collections import PathCollection
from matplotlib.transforms import Bbox

from model.graph.scene_graph import SceneGraph
from model.nn.predictor import Predictor
from model.paths import data_dir
from planner import PlanOptions, StartNode, StartPosition
from service.cli.plan_plot import (
    LABEL_GID,
    ROUTE_COLOUR,
    START_GID,
    PlotError,
    draw_plan,
    node_positions,
    render_plan,
    room_name,
)
from service.pipeline import plan_body
from tests.service.support import CHECKPOINT, EXAMPLE_GRAPH

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
TASK = "fetch a chair to drag"


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    return Predictor.from_checkpoint(CHECKPOINT)


@pytest.fixture(scope="module")
def office() -> SceneGraph:
    return SceneGraph.from_dict(json.loads(EXAMPLE_GRAPH.read_text("utf-8")))


def plan_of(graph: SceneGraph, predictor: Predictor, start: Any) -> dict[str, Any]:
    return plan_body(graph, predictor, TASK, start, PlanOptions())


def drawn(fig: Any) -> dict[str, Any]:
    """Placed labels (text, anchor, pixel extent), the start marker's extent and route lines."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    (ax,) = [a for a in fig.axes if a.get_xlabel()]
    labels = [
        (t.get_text(), t.get_gid().split(":", 1)[1], t.get_window_extent(renderer))
        for t in ax.texts
        if (t.get_gid() or "").startswith(LABEL_GID + ":")
    ]
    starts = [
        c for c in ax.collections if isinstance(c, PathCollection) and c.get_gid() == START_GID
    ]
    route = [
        line.get_xydata().tolist()
        for line in ax.lines
        if line.get_color() == ROUTE_COLOUR and len(line.get_xydata()) >= 2
    ]
    start = None
    if starts:  # the star's square: its offset in pixels ± half its size (sizes are points²)
        x, y = ax.transData.transform(starts[0].get_offsets()[0])
        r = (starts[0].get_sizes()[0] ** 0.5) / 2 * fig.dpi / 72
        start = Bbox.from_extents(x - r, y - r, x + r, y + r)
    return {"ax": ax, "labels": labels, "start": start, "route": route}


def assert_no_overlaps(d: dict[str, Any]) -> None:
    assert len(d["labels"]) >= 3
    for (ta, _, a), (tb, _, b) in combinations(d["labels"], 2):
        assert not a.overlaps(b), f"labels {ta!r} and {tb!r} overlap"
    if d["start"] is not None:
        for text, _, box in d["labels"]:
            assert not box.overlaps(d["start"]), f"the start marker covers {text!r}"


def test_office_example(office: SceneGraph, predictor: Predictor, tmp_path: Path) -> None:
    plan = plan_of(office, predictor, StartNode("corridor"))
    fig = render_plan(office, plan, "corridor")
    d = drawn(fig)
    assert_no_overlaps(d)
    texts = {text for text, _, _ in d["labels"]}
    assert {"office · open office", "kitchen", "start"} <= texts
    assert "#1 " + plan["targets"][0]["id"] in texts
    assert f"visit 1: {plan['room_order'][0]['arrival_cost']:.1f} m" in texts
    assert d["ax"].get_xlabel() == "x (m)" and d["ax"].get_ylabel() == "y (m)"
    # The route: one line per leg, through the positions of the leg's path nodes.
    pos = node_positions(office)
    legs = [[list(pos[n]) for n in visit["path"]] for visit in plan["room_order"]]
    assert d["route"] == [leg for leg in legs if len(leg) >= 2]
    assert any(len(leg) == 3 for leg in legs)  # meeting_room → corridor → kitchen
    out = draw_plan(office, plan, "corridor", tmp_path / "plan.png")
    assert out.read_bytes()[:8] == PNG_MAGIC


def test_the_drawing_is_reproducible(office: SceneGraph, predictor: Predictor) -> None:
    plan = plan_of(office, predictor, StartNode("corridor"))
    first, again = (drawn(render_plan(office, plan, "corridor")) for _ in range(2))
    assert [(t, a, b.bounds) for t, a, b in first["labels"]] == [
        (t, a, b.bounds) for t, a, b in again["labels"]
    ]


def test_from_a_start_position_the_first_leg_starts_there(
    office: SceneGraph, predictor: Predictor
) -> None:
    plan = plan_of(office, predictor, StartPosition((1.0, -1.0, 0.0)))
    d = drawn(render_plan(office, plan, (1.0, -1.0, 0.0)))
    assert_no_overlaps(d)
    assert d["route"][0][0] == [1.0, -1.0]


def test_room_names() -> None:
    g = SceneGraph.from_dict(
        {
            "nodes": [
                {"id": "b", "layer": "building", "label": "building"},
                {
                    "id": "R(0)",
                    "layer": "room",
                    "label": "room",
                    "metadata": {"mp3d_region_label": "bedroom"},
                },
                {"id": "kitchen", "layer": "room", "label": "kitchen"},
                {"id": "r2", "layer": "room", "label": "room"},
            ],
            "edges": [
                {"source": "b", "target": r, "relation": "contains"}
                for r in ("R(0)", "kitchen", "r2")
            ],
        }
    )
    assert [room_name(g.node(r)) for r in ("R(0)", "kitchen", "r2")] == [
        "R(0) · bedroom",
        "kitchen",
        "r2 · room",
    ]


def test_a_graph_without_positions_cannot_be_drawn(predictor: Predictor) -> None:
    g = SceneGraph.from_dict(
        {
            "nodes": [
                {"id": "b", "layer": "building", "label": "building"},
                {"id": "r1", "layer": "room", "label": "office"},
                {"id": "c1", "layer": "object", "label": "chair"},
            ],
            "edges": [
                {"source": "b", "target": "r1", "relation": "contains"},
                {"source": "r1", "target": "c1", "relation": "contains"},
            ],
        }
    )
    plan = plan_of(g, predictor, StartNode("r1"))
    with pytest.raises(PlotError, match="no node positions"):
        render_plan(g, plan, "r1")


def test_matterport_house_rooms_read_their_ids_and_region_labels(
    predictor: Predictor, tmp_path: Path
) -> None:
    root = data_dir(None)
    house = root / "mp3d" / "example_mp3d_scene.house" if root is not None else None
    if house is None or not house.is_file():
        pytest.skip("no Matterport house under ../shared/data/mp3d (licensed data)")
    out = tmp_path / "house.json"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "service.cli.main",
            "import",
            "--from",
            "mp3d",
            str(house),
            "--out",
            str(out),
        ],
        check=True,
        capture_output=True,
    )
    graph = SceneGraph.from_dict(json.loads(out.read_text("utf-8")))
    start = "R(0)"
    plan = plan_of(graph, predictor, StartNode(start))
    d = drawn(render_plan(graph, plan, start))
    assert_no_overlaps(d)
    room_labels = [
        text for text, anchor, _ in d["labels"] if anchor.startswith("R(") and "·" in text
    ]
    assert "R(0) · bedroom" in room_labels
    assert not any(text.endswith("· room") for text in room_labels)
