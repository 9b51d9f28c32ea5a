"""The jobs behind the HTTP routes and the CLI: parse a graph, estimate affordances, plan.

Everything here raises typed domain errors; the routes and commands turn them into HTTP errors or
exit codes. `parse_graph` is the one place a request's graph JSON becomes a `SceneGraph`, so other
input formats (e.g. a `graph_format` field) can be dispatched from here.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from model.predictor import ModelInfo, Prediction, Predictor
from model.scene_graph import SceneGraph
from planner import (
    Plan,
    PlanOptions,
    StartNode,
    StartPosition,
    Task,
    make_plan,
    parse_task,
)


class GraphTooLargeError(ValueError):
    """The graph has more nodes than the configured limit."""

    def __init__(self, num_nodes: int, limit: int):
        self.num_nodes = num_nodes
        self.limit = limit
        super().__init__(
            f"graph has {num_nodes} nodes; at most {limit} are accepted (CECI_MAX_NODES)"
        )


def parse_graph(data: Mapping[str, Any], max_nodes: int | None = None) -> SceneGraph:
    """Validate graph JSON. Raises GraphTooLargeError (checked first) or SceneGraphError."""
    nodes = data.get("nodes") if isinstance(data, Mapping) else None
    if max_nodes is not None and isinstance(nodes, list) and len(nodes) > max_nodes:
        raise GraphTooLargeError(len(nodes), max_nodes)
    return SceneGraph.from_dict(data)


def merge_warnings(*groups: list[str]) -> list[str]:
    """Concatenate warning lists, dropping repeats, keeping first-seen order."""
    return list(dict.fromkeys(w for group in groups for w in group))


def node_affordances(
    graph: SceneGraph, prediction: Prediction, category: str | None = None
) -> list[dict[str, Any]]:
    """`[{"id", "label", "category", "affordances"}]` in input order, optionally one category."""
    return [
        {
            "id": nid,
            "label": graph.node(nid).label,
            "category": prediction.categories[nid],
            "affordances": dict(dist),
        }
        for nid, dist in prediction.affordances.items()
        if category is None or prediction.categories[nid] == category
    ]


def model_info(info: ModelInfo) -> dict[str, str]:
    return {"name": info.name, "version": info.version, "sha256": info.sha256}


def affordance_body(graph: SceneGraph, predictor: Predictor) -> dict[str, Any]:
    """The POST /affordance response for a validated graph."""
    prediction = predictor.predict(graph)
    return {
        "nodes": node_affordances(graph, prediction),
        "model": model_info(predictor.info),
        "warnings": merge_warnings(prediction.warnings),
    }


def plan_body(
    graph: SceneGraph,
    predictor: Predictor,
    task: str | Mapping[str, str],
    start: StartPosition | StartNode,
    options: PlanOptions,
) -> dict[str, Any]:
    """The POST /plan response. Raises TaskParseError, StartError or PlannerError."""
    parsed: Task = parse_task(task, predictor.taxonomy)
    prediction = predictor.predict(graph)
    plan: Plan = make_plan(
        graph, prediction.affordances, parsed, start, predictor.taxonomy, options
    )
    body = plan.to_dict()
    body["warnings"] = merge_warnings(list(body.get("warnings", [])), prediction.warnings)
    body["affordances"] = node_affordances(graph, prediction, parsed.category)
    return body
