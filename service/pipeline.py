"""The jobs behind the HTTP routes and the CLI: parse a graph, estimate affordances, plan.

Everything here raises typed domain errors; the routes and commands turn them into HTTP errors or
exit codes. `parse_graph` is where parsed graph JSON becomes a `SceneGraph`, under the service's
`GraphLimits`: our own shape (`"scene_graph"`, checked by `model.graph.document`) or a saved
Spark-DSG (Hydra) document (`"spark_dsg"`), chosen by `graph_format` or detected by the
document's `SPARK_DSG_header` key. The HTTP body path decodes our shape straight from the
request bytes (`service.api.json_body`) and hands the routes a `SceneGraph` already.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from model.graph.document import limit_problems, parse_graph_data
from model.graph.errors import GraphTooLargeError as GraphTooLargeError  # re-exported
from model.graph.errors import Problem, SceneGraphError
from model.graph.scene_graph import SceneGraph
from model.graph.types import GraphLimits
from model.interop.spark_dsg import (
    ConvertedGraph,
    SparkDsgError,
    from_spark_dsg,
    is_spark_dsg_document,
    load_spark_dsg,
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
from planner.limits import WorkBudget

GraphFormat = Literal["scene_graph", "spark_dsg"]
GRAPH_FORMATS: tuple[GraphFormat, ...] = ("scene_graph", "spark_dsg")
SPARK_DSG_WARNING_PREFIX = "Spark-DSG import: "
# What a malformed document can make spark_dsg's loader or the converter raise besides
# SparkDsgError (e.g. TypeError for a graph `metadata` that is not an object).
_UNREADABLE = (RuntimeError, TypeError, ValueError, KeyError, AttributeError, OverflowError)


def graph_limits(settings: Any) -> GraphLimits:
    """The graph limits a `Settings` configures (`CECI_MAX_NODES`, `CECI_MAX_NAME_CHARS`,
    `CECI_MAX_COORDINATE_M`)."""
    return GraphLimits.from_settings(settings)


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
    data: SceneGraph | Mapping[str, Any],
    limits: GraphLimits | None = None,
    graph_format: GraphFormat | None = None,
) -> SceneGraph:
    """Validate graph JSON in `graph_format` (default: `detect_format`); a `SceneGraph` (as the
    HTTP body path gives) is returned as it is.

    Raises GraphTooLargeError (checked first, on the document's `nodes` list), SceneGraphError
    listing every problem (for a Spark-DSG document: what is unreadable, at the graph root, or
    values over the limits) or, for Spark-DSG without the `ceci-planner[hydra]` extra,
    MissingExtraError.
    """
    if isinstance(data, SceneGraph):
        return data
    fmt = graph_format if graph_format is not None else detect_format(data)
    if fmt == "spark_dsg":
        nodes = data.get("nodes") if isinstance(data, Mapping) else None
        if limits is not None and isinstance(nodes, list) and len(nodes) > limits.max_nodes:
            raise GraphTooLargeError(len(nodes), limits.max_nodes)
        return read_spark_dsg_input(data, limits).converted.graph
    return parse_graph_data(data, limits)


def read_spark_dsg_input(
    source: Mapping[str, Any] | str | os.PathLike[str], limits: GraphLimits | None = None
) -> SparkDsgInput:
    """Read a Spark-DSG document (parsed JSON, or a `.json`/`.sparkdsg` file) and convert it.

    Raises SceneGraphError naming what is unreadable or which values are over `limits`,
    GraphTooLargeError (on the converted graph) or MissingExtraError.
    """
    try:
        loaded = load_spark_dsg(source)
        dsg = loaded.dsg
        converted = from_spark_dsg(dsg, load_warnings=loaded.warnings)
    except SceneGraphError:
        raise
    except SparkDsgError as exc:
        raise SceneGraphError(Problem((), p) for p in exc.problems) from exc
    except _UNREADABLE as exc:
        msg = f"not a readable Spark-DSG graph ({type(exc).__name__}: {exc})"
        raise SceneGraphError([Problem((), msg)]) from exc
    graph = converted.graph
    if limits is not None:
        if len(graph.nodes) > limits.max_nodes:
            raise GraphTooLargeError(len(graph.nodes), limits.max_nodes)
        problems = limit_problems(graph, limits)
        if problems:
            raise SceneGraphError(problems)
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
    budget: WorkBudget | None = None,
) -> dict[str, Any]:
    """The POST /plan response. Raises TaskParseError, StartError or PlannerError (and
    WorkCancelled when `budget` stops the planner)."""
    parsed: Task = parse_task(task, predictor.taxonomy)
    prediction = predictor.predict(graph)
    plan: Plan = make_plan(
        graph, prediction.affordances, parsed, start, predictor.taxonomy, options, budget=budget
    )
    body = plan.to_dict()
    body["warnings"] = merge_warnings(list(body.get("warnings", [])), prediction.warnings)
    body["affordances"] = node_affordances(graph, prediction, parsed.category)
    return body
