"""The `example NAME` blocks: a shell command and what it prints, its request sent to the app in
process (the shipped model, the graphs of `examples/`)."""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from typing import Any

from model.paths import REPO_ROOT
from service.docs.fillers import app

EXAMPLE_GRAPH = REPO_ROOT / "examples" / "office_floor.json"
HYDRA_GRAPH = REPO_ROOT / "examples" / "hydra_office_floor.json"
ROUND = "map_values(. * 1000 | round / 1000)"
ROUND_ALL = 'walk(if type == "number" then . * 1000 | round / 1000 else . end)'
POST = "curl -s -X POST localhost:8000/{} -H 'Content-Type: application/json' \\\n    "
NO_LABELS = {"use_labels": False}
NEW_NODES = [("seat_9", "rolling desk seat"), ("bin_9", "white plastic bin")]
BAD_GRAPH = {
    "nodes": [
        {"id": "r", "layer": "room", "label": "room"},
        {"id": "c", "layer": "object", "label": "chair", "position": [0, 1]},
    ],
    "edges": [],
}
Reply = dict[str, Any]
# (the command shown, the path, the body (None: GET), what the command prints)
Example = tuple[str, str, Callable[[], Any] | None, Callable[[Reply], Any]]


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
    """As jq prints it: a list one compact item per line (`-c`); an object one key per line,
    a list value one item per line."""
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


def _post(
    path: str,
    fields: dict[str, Any],
    jq: str,
    show: Callable[[Reply], Any],
    new_nodes: Sequence[tuple[str, str]] = (),
) -> Example:
    """A POST of the example graph (in /tmp/ov.json with `new_nodes`) and `fields`."""
    graph = "$(cat /tmp/ov.json)" if new_nodes else "$(cat examples/office_floor.json)"
    body = f'\\"graph\\": {graph}'
    for key, value in fields.items():  # wrapped at 110 characters
        part = f"{json.dumps(key)}: {json.dumps(value)}".replace('"', '\\"')
        fits = len(body.rsplit("\n", 1)[-1]) + len(part) < 110
        body += (", " if fits else ",\n         ") + part
    command = POST.format(path) + f'-d "{{{body}}}" \\\n  | jq {jq}'
    if new_nodes:  # the command that writes /tmp/ov.json first
        nodes = ", ".join(
            f'{{"id": "{i}", "layer": "object", "label": "{t}"}}' for i, t in new_nodes
        )
        edges = ", ".join(f'{{"source": "kitchen", "target": "{i}"}}' for i, _ in new_nodes)
        command = (
            f"jq '.nodes += [{nodes}]\n      | .edges += [{edges}]' examples/office_floor.json"
            f" > /tmp/ov.json\n$ {command}"
        )
    return command, f"/{path}", lambda: {"graph": _graph(new_nodes), **fields}, show


def _chairs(r: Reply) -> list[Any]:
    chairs = [[n["id"], n["success"]] for n in r["nodes"] if n["category"] == "chair"]
    return chairs + [[room["id"], room["success"]["chair"]] for room in r["rooms"]]


def _hydra_body() -> str:
    """As the shell builds it: Spark-DSG ids are 64-bit integers, so the graph stays text."""
    return (
        '{"use_labels": false, "task": "I need a container to throw away garbage", "start": '
        f'{{"node": "R(1)"}}, "graph": {HYDRA_GRAPH.read_text(encoding="utf-8")}}}'
    )


EXAMPLES: dict[str, Example] = {
    "readyz": ("curl -s localhost:8000/readyz", "/readyz", None, lambda r: [r]),
    "affordance": _post(
        "affordance",
        NO_LABELS,
        f"-c '.nodes[] | [.id, .category, (.affordances | {ROUND})]'",
        lambda r: [[n["id"], n["category"], n["affordances"]] for n in r["nodes"]],
    ),
    "success": _post(
        "affordance",
        NO_LABELS,
        f'-c \'(.nodes[] | select(.category == "chair") | [.id, (.success | {ROUND})]),\n'
        f"           (.rooms[] | [.id, (.success.chair | {ROUND})])'",
        _chairs,
    ),
    "plan": _post(
        "plan",
        {"task": "fetch a chair to drag", "start": {"node": "corridor"}}
        | {"options": {"max_targets": 3}, **NO_LABELS},
        f"'del(.affordances) | {ROUND_ALL}'",
        lambda r: {k: v for k, v in r.items() if k != "affordances"},
    ),
    "graph-error": (
        POST.format("affordance") + f"-d '{json.dumps({'graph': BAD_GRAPH})}'",
        "/affordance",
        lambda: {"graph": BAD_GRAPH},
        lambda r: [r],
    ),
    "task-error": _post(
        "plan",
        {"task": "fetch a chair", "start": {"node": "corridor"}},
        "-c '.detail[], .understood, (.supported | keys)'",
        lambda r: [*r["detail"], r["understood"], sorted(r["supported"])],
    ),
    "labels": _post(
        "affordance",
        {},
        f"-c '.nodes[] | [.id, .source, (.affordances | {ROUND})]'",
        lambda r: [[n["id"], n["source"], n["affordances"]] for n in r["nodes"]],
    ),
    "open-vocab": _post(
        "affordance",
        {},
        '-c \'(.nodes[] | select(.id | endswith("_9")) | [.id, .category, .source, '
        f"(.affordances | {ROUND})]), .warnings[]'",
        lambda r: (
            [
                [n["id"], n["category"], n["source"], n["affordances"]]
                for n in r["nodes"]
                if n["id"].endswith("_9")
            ]
            + r["warnings"]
        ),
        NEW_NODES,
    ),
    "explain": _post(
        "affordance",
        {**NO_LABELS, "explain": True},
        '-c \'.nodes[] | select(.id == "trash_1") | .explanation.reasons[:3][]\n'
        f"           | [.node, .label, (.effect | {ROUND})]'",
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
        lambda r: {
            "targets": [{k: t[k] for k in ("id", "room", "probability")} for t in r["targets"]],
            "room_order": [visit["room"] for visit in r["room_order"]],
            "expected_cost": r["expected_cost"],
        },
    ),
}


class ExampleRunner:
    """Sends the example requests to the app, started (model loaded) on first use."""

    def __init__(self, stack: ExitStack) -> None:
        self._stack = stack

    @functools.cached_property
    def _client(self) -> Any:
        from fastapi.testclient import TestClient

        return self._stack.enter_context(TestClient(app(), base_url="http://localhost"))

    def __call__(self, name: str) -> str:
        command, path, body, show = EXAMPLES[name]
        made = body() if body is not None else None
        if made is None:
            reply = self._client.get(path)
        else:
            kwargs = {"content": made} if isinstance(made, str) else {"json": made}
            reply = self._client.post(path, headers={"Content-Type": "application/json"}, **kwargs)
        return f"```console\n$ {command}\n{_printed(_rounded(show(reply.json())))}\n```\n"
