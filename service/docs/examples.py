"""The `example NAME` blocks: a shell command and what it prints, by sending its request to the
app in process (`TestClient`, the shipped model) with the example graphs of `examples/`."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from typing import Any

from model.paths import REPO_ROOT

EXAMPLE_GRAPH = REPO_ROOT / "examples" / "office_floor.json"
HYDRA_GRAPH = REPO_ROOT / "examples" / "hydra_office_floor.json"


def _rounded(value: Any) -> Any:
    """jq's `. * 1000 | round / 1000` on every number (half away from zero)."""
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    if isinstance(value, float):
        r = math.copysign(math.floor(abs(value) * 1000 + 0.5), value) / 1000
        return int(r) if r.is_integer() else r
    return value


def _compact(value: Any) -> str:
    return json.dumps(value, ensure_ascii=False, separators=(",", ":"))


def _printed(value: Any) -> str:
    """A list one compact item per line (`jq -c`); an object one key per line, a list value
    one item per line (jq's output, re-indented)."""
    if isinstance(value, list):
        return "\n".join(_compact(v) for v in value)
    lines = []
    for key, v in value.items():
        if isinstance(v, list) and v:
            items = ",\n".join(f"    {_compact(x)}" for x in v)
            lines.append(f'  "{key}": [\n{items}\n  ]')
        else:
            lines.append(f'  "{key}": {_compact(v)}')
    return "{\n" + ",\n".join(lines) + "\n}"


def _graph(extra: Sequence[tuple[str, str]] = ()) -> dict[str, Any]:
    """The example graph, with `(id, label)` objects added to its kitchen."""
    graph: dict[str, Any] = json.loads(EXAMPLE_GRAPH.read_text(encoding="utf-8"))
    graph["nodes"] += [{"id": i, "layer": "object", "label": label} for i, label in extra]
    graph["edges"] += [{"source": "kitchen", "target": i} for i, _ in extra]
    return graph


ROUND = "map_values(. * 1000 | round / 1000)"
ROUND_ALL = 'walk(if type == "number" then . * 1000 | round / 1000 else . end)'
POST = "curl -s -X POST localhost:8000/{} -H 'Content-Type: application/json' \\\n    "
GRAPH = '-d "{\\"graph\\": $(cat examples/office_floor.json)'
NO_LABELS = ', \\"use_labels\\": false'
NEW_NODES = [("seat_9", "rolling desk seat"), ("bin_9", "white plastic bin")]
BAD_GRAPH = {
    "nodes": [
        {"id": "r", "layer": "room", "label": "room"},
        {"id": "c", "layer": "object", "label": "chair", "position": [0, 1]},
    ],
    "edges": [],
}
Reply = dict[str, Any]


def _chairs(r: Reply) -> list[Any]:
    chairs = [[n["id"], n["success"]] for n in r["nodes"] if n["category"] == "chair"]
    return chairs + [[room["id"], room["success"]["chair"]] for room in r["rooms"]]


def _hydra_plan(r: Reply) -> dict[str, Any]:
    return {
        "targets": [{k: t[k] for k in ("id", "room", "probability")} for t in r["targets"]],
        "room_order": [visit["room"] for visit in r["room_order"]],
        "expected_cost": r["expected_cost"],
    }


def _hydra_body() -> str:
    """As the shell builds it: Spark-DSG ids are 64-bit integers, so the graph stays text."""
    return (
        '{"use_labels": false, "task": "I need a container to throw away garbage", "start": '
        f'{{"node": "R(1)"}}, "graph": {HYDRA_GRAPH.read_text(encoding="utf-8")}}}'
    )


# name → (the command shown, the path, the body (None: GET), what the command prints)
EXAMPLES: dict[str, tuple[str, str, Callable[[], Any] | None, Callable[[Reply], Any]]] = {
    "readyz": ("curl -s localhost:8000/readyz", "/readyz", None, lambda r: [r]),
    "affordance": (
        POST.format("affordance") + GRAPH + NO_LABELS + '}" \\\n'
        f"  | jq -c '.nodes[] | [.id, .category, (.affordances | {ROUND})]'",
        "/affordance",
        lambda: {"graph": _graph(), "use_labels": False},
        lambda r: [[n["id"], n["category"], n["affordances"]] for n in r["nodes"]],
    ),
    "success": (
        POST.format("affordance") + GRAPH + NO_LABELS + '}" \\\n'
        '  | jq -c \'(.nodes[] | select(.category == "chair") | [.id, (.success | '
        f"{ROUND})]),\n           (.rooms[] | [.id, (.success.chair | {ROUND})])'",
        "/affordance",
        lambda: {"graph": _graph(), "use_labels": False},
        _chairs,
    ),
    "plan": (
        POST.format("plan") + GRAPH + ', \\"task\\": \\"fetch a chair to drag\\",\n'
        '         \\"start\\": {\\"node\\": \\"corridor\\"}, \\"options\\": {\\"max_targets\\": 3}'
        + NO_LABELS
        + '}" \\\n'
        f"  | jq 'del(.affordances) | {ROUND_ALL}'",
        "/plan",
        lambda: {
            "graph": _graph(),
            "task": "fetch a chair to drag",
            "start": {"node": "corridor"},
            "options": {"max_targets": 3},
            "use_labels": False,
        },
        lambda r: {k: v for k, v in r.items() if k != "affordances"},
    ),
    "graph-error": (
        POST.format("affordance") + f"-d '{json.dumps({'graph': BAD_GRAPH})}'",
        "/affordance",
        lambda: {"graph": BAD_GRAPH},
        lambda r: [r],
    ),
    "task-error": (
        POST.format("plan")
        + GRAPH
        + ', \\"task\\": \\"fetch a chair\\", \\"start\\": {\\"node\\": \\"corridor\\"}}" \\\n'
        "  | jq -c '.detail[], .understood, (.supported | keys)'",
        "/plan",
        lambda: {"graph": _graph(), "task": "fetch a chair", "start": {"node": "corridor"}},
        lambda r: [*r["detail"], r["understood"], sorted(r["supported"])],
    ),
    "labels": (
        POST.format("affordance") + GRAPH + '}" \\\n'
        f"  | jq -c '.nodes[] | [.id, .source, (.affordances | {ROUND})]'",
        "/affordance",
        lambda: {"graph": _graph()},
        lambda r: [[n["id"], n["source"], n["affordances"]] for n in r["nodes"]],
    ),
    "open-vocab": (
        "jq '.nodes += ["
        + ", ".join(f'{{"id": "{i}", "layer": "object", "label": "{t}"}}' for i, t in NEW_NODES)
        + "]\n      | .edges += ["
        + ", ".join(f'{{"source": "kitchen", "target": "{i}"}}' for i, _ in NEW_NODES)
        + "]' examples/office_floor.json > /tmp/ov.json\n$ "
        + POST.format("affordance")
        + '-d "{\\"graph\\": $(cat /tmp/ov.json)}" \\\n'
        '  | jq -c \'(.nodes[] | select(.id | endswith("_9")) | [.id, .category, .source, '
        f"(.affordances | {ROUND})]), .warnings[]'",
        "/affordance",
        lambda: {"graph": _graph(NEW_NODES)},
        lambda r: (
            [
                [n["id"], n["category"], n["source"], n["affordances"]]
                for n in r["nodes"]
                if n["id"].endswith("_9")
            ]
            + r["warnings"]
        ),
    ),
    "explain": (
        POST.format("affordance") + GRAPH + NO_LABELS + ', \\"explain\\": true}" \\\n'
        '  | jq -c \'.nodes[] | select(.id == "trash_1") | .explanation.reasons[:3][]\n'
        f"           | [.node, .label, (.effect | {ROUND})]'",
        "/affordance",
        lambda: {"graph": _graph(), "use_labels": False, "explain": True},
        lambda r: [
            [x["node"], x["label"], x["effect"]]
            for n in r["nodes"]
            if n["id"] == "trash_1"
            for x in n["explanation"]["reasons"][:3]
        ],
    ),
    "hydra": (
        '{ printf \'{"use_labels": false, "task": "I need a container to throw away garbage", '
        '"start": {"node": "R(1)"}, "graph": \'\n'
        "    cat examples/hydra_office_floor.json; printf '}'; } \\\n"
        "  | curl -s localhost:8000/plan -H 'Content-Type: application/json' --data-binary @- \\\n"
        "  | jq -c '{targets: [.targets[] | {id, room, probability}], room_order: "
        f"[.room_order[].room],\n           expected_cost}} | {ROUND_ALL}'",
        "/plan",
        _hydra_body,
        _hydra_plan,
    ),
}


class ExampleRunner:
    """Sends the example requests to one app, started (model loaded) on first use."""

    def __init__(self, stack: ExitStack) -> None:
        self._stack = stack
        self._client: Any = None

    def __call__(self, name: str) -> str:
        if self._client is None:
            from fastapi.testclient import TestClient

            from service.api.app import create_app
            from service.api.config import Settings

            app = create_app(Settings(log_level="warning"))
            self._client = self._stack.enter_context(TestClient(app, base_url="http://localhost"))
        command, path, body, show = EXAMPLES[name]
        if body is None:
            reply = self._client.get(path)
        else:
            made = body()
            kwargs = {"content": made} if isinstance(made, str) else {"json": made}
            reply = self._client.post(path, headers={"Content-Type": "application/json"}, **kwargs)
        return f"```console\n$ {command}\n{_printed(_rounded(show(reply.json())))}\n```\n"
