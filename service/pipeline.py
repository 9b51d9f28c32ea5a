"""The jobs behind the HTTP routes and the CLI: parse a graph, estimate affordances, plan.

Everything here raises typed domain errors; the routes and commands turn them into HTTP errors or
exit codes. `parse_graph` is the one place a request's graph JSON becomes a `SceneGraph`: our own
shape (`"scene_graph"`) or a saved Spark-DSG (Hydra) document (`"spark_dsg"`), chosen by
`graph_format` or detected by the document's `SPARK_DSG_header` key.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from model.graph.scene_graph import Problem, SceneGraph, SceneGraphError
from model.interop.spark_dsg import (
    ConvertedGraph,
    SparkDsgError,
    from_spark_dsg,
    is_spark_dsg_document,
    read_spark_dsg,
)
from model.nn.predictor import ModelInfo, Prediction, Predictor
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


GraphFormat = Literal["scene_graph", "spark_dsg"]
GRAPH_FORMATS: tuple[GraphFormat, ...] = ("scene_graph", "spark_dsg")
SPARK_DSG_WARNING_PREFIX = "Spark-DSG import: "
# What a malformed document can make spark_dsg's loader or the converter raise besides
# SparkDsgError (e.g. TypeError for a graph `metadata` that is not an object).
_UNREADABLE = (RuntimeError, TypeError, ValueError, KeyError, AttributeError, OverflowError)


def detect_format(data: Any) -> GraphFormat:
    """`"spark_dsg"` for a document with a `SPARK_DSG_header` key (or the older Spark-DSG shape)."""
    return "spark_dsg" if is_spark_dsg_document(data) else "scene_graph"


@dataclass(frozen=True, slots=True)
class SparkDsgInput:
    """A Spark-DSG graph as read (`dsg`, a `spark_dsg.DynamicSceneGraph`) and converted to ours.

    `converted.graph.warnings` also carries the conversion warnings, so that predictions and plans
    report them.
    """

    dsg: Any
    converted: ConvertedGraph


def parse_graph(
    data: Mapping[str, Any], max_nodes: int | None = None, graph_format: GraphFormat | None = None
) -> SceneGraph:
    """Validate graph JSON in `graph_format` (default: `detect_format`).

    Raises GraphTooLargeError (checked first, on the document's `nodes` list), SceneGraphError
    (for a Spark-DSG document: one problem naming what is unreadable, at the graph root) or, for
    Spark-DSG without the `ceci-planner[hydra]` extra, MissingExtraError.
    """
    nodes = data.get("nodes") if isinstance(data, Mapping) else None
    if max_nodes is not None and isinstance(nodes, list) and len(nodes) > max_nodes:
        raise GraphTooLargeError(len(nodes), max_nodes)
    fmt = graph_format if graph_format is not None else detect_format(data)
    if fmt == "spark_dsg":
        return read_spark_dsg_input(data, max_nodes).converted.graph
    return SceneGraph.from_dict(data)


def read_spark_dsg_input(
    source: Mapping[str, Any] | str | os.PathLike[str], max_nodes: int | None = None
) -> SparkDsgInput:
    """Read a Spark-DSG document (parsed JSON, or a `.json`/`.sparkdsg` file) and convert it.

    Raises SceneGraphError naming what is unreadable, GraphTooLargeError (on the converted graph)
    or MissingExtraError.
    """
    try:
        dsg = read_spark_dsg(source)
        converted = from_spark_dsg(dsg)
    except SceneGraphError:
        raise
    except SparkDsgError as exc:
        raise SceneGraphError(Problem((), p) for p in exc.problems) from exc
    except _UNREADABLE as exc:
        msg = f"not a readable Spark-DSG graph ({type(exc).__name__}: {exc})"
        raise SceneGraphError([Problem((), msg)]) from exc
    graph = converted.graph
    if max_nodes is not None and len(graph.nodes) > max_nodes:
        raise GraphTooLargeError(len(graph.nodes), max_nodes)
    graph.warnings.extend(SPARK_DSG_WARNING_PREFIX + w for w in converted.warnings)
    return SparkDsgInput(dsg, converted)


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
