"""The jobs behind the HTTP routes and the CLI: parse a graph, estimate affordances, plan.

Everything here raises typed domain errors; the routes and commands turn them into HTTP errors or
exit codes. `parse_graph` is where a request's parsed graph JSON becomes a `SceneGraph`, under
the service's `GraphLimits`, in the format `model.interop.formats.detect` finds. The HTTP body
path decodes our shape straight from the request bytes (`service.api.json_body`) and hands the
routes a `SceneGraph` already.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from model.graph.scene_graph import SceneGraph
from model.graph.types import GraphLimits
from model.interop import formats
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


def graph_limits(settings: Any) -> GraphLimits:
    """The graph limits a `Settings` configures (`CECI_MAX_NODES`, `CECI_MAX_NAME_CHARS`,
    `CECI_MAX_COORDINATE_M`)."""
    return GraphLimits.from_settings(settings)


def parse_graph(
    data: SceneGraph | Mapping[str, Any], limits: GraphLimits | None = None
) -> SceneGraph:
    """Validate a request's graph JSON in the format `formats.detect` finds; a `SceneGraph` (as
    the HTTP body path gives) is returned as it is.

    Raises GraphTooLargeError (checked first, on the document's `nodes` list), SceneGraphError
    listing every problem (for another format: what is unreadable, at the graph root, or values
    over the limits) or MissingExtraError (the format's optional package is not installed).
    """
    if isinstance(data, SceneGraph):
        return data
    read = formats.detect(data).read
    assert read is not None  # `detect` finds served formats only
    return read(data, limits).graph


def merge_warnings(*groups: list[str]) -> list[str]:
    """Concatenate warning lists, dropping repeats, keeping first-seen order."""
    return list(dict.fromkeys(w for group in groups for w in group))


Estimates = dict[str, dict[str, float]]  # object id → {affordance: probability}
RoomEstimates = dict[str, dict[str, dict[str, float]]]  # room id → {category: {affordance: P}}


def success_estimates(prediction: Prediction) -> Estimates:
    """Per object, P(it affords a) for each affordance of its category (a distribution-only
    model, v1, answers with its distribution values: `Predictor` fills them)."""
    return prediction.success


def room_estimates(prediction: Prediction) -> RoomEstimates:
    """Per room, P(it holds an object of category c that affords a): the v2 model's room head
    (raised to its objects' success), or v1's independence product 1 − Π(1 − p_i) of the room's
    objects of the category (0 where it has none), both filled by `Predictor`."""
    return prediction.rooms


def node_affordances(
    graph: SceneGraph, prediction: Prediction, category: str | None = None
) -> list[dict[str, Any]]:
    """`[{"id", "label", "category", "affordances", "success"}]` in input order, optionally one
    category: the distribution and the success probabilities of each object; plus `source` and
    `explanation` when the prediction has them (use_labels, explain)."""
    success = success_estimates(prediction)
    nodes = [
        {
            "id": nid,
            "label": graph.node(nid).label,
            "category": prediction.categories[nid],
            "affordances": dict(dist),
            "success": success[nid],  # read-only from here on: no copy
        }
        for nid, dist in prediction.affordances.items()
        if category is None or prediction.categories[nid] == category
    ]
    if prediction.sources or prediction.explanations:
        add_label_fields(nodes, prediction)
    return nodes


def add_label_fields(nodes: list[dict[str, Any]], prediction: Prediction) -> None:
    """Add each node's `source` and `explanation` (in place), where the prediction has them."""
    sources, explanations = prediction.sources, prediction.explanations
    for item in nodes:
        nid = item["id"]
        if nid in sources:
            item["source"] = sources[nid]
        if nid in explanations:
            item["explanation"] = explanations[nid].to_dict()


def configure_labels(predictor: Predictor, settings: Any) -> str | None:
    """Apply the label and explanation settings (`CECI_LABEL_WEIGHT`, `CECI_OPEN_VOCAB_*`,
    `CECI_EXPLAIN_*`) and load the open vocabulary now; returns why it is unavailable, or None."""
    from model.nn.explain import ExplainConfig
    from model.taxonomy.label_evidence import LabelConfig

    layers = predictor.labels
    layers.label_config = LabelConfig(
        weight=settings.label_weight, open_vocab_weight=settings.open_vocab_weight
    )
    layers.explain_config = ExplainConfig(
        top_k=settings.explain_top_k, max_nodes=settings.explain_max_nodes
    )
    layers.open_vocab_threshold = settings.open_vocab_threshold
    return layers.warm(predictor.mapping)


def room_list(graph: SceneGraph, rooms: RoomEstimates) -> list[dict[str, Any]]:
    """`[{"id", "label", "success"}]` for every room of `rooms` (graph order)."""
    node = graph.node
    return [{"id": r, "label": node(r).label, "success": cats} for r, cats in rooms.items()]


def model_info(info: ModelInfo) -> dict[str, str]:
    return {"name": info.name, "version": info.version, "sha256": info.sha256}


def affordance_body(
    graph: SceneGraph, predictor: Predictor, use_labels: bool = True, explain: bool = False
) -> dict[str, Any]:
    """The POST /affordance response for a validated graph. With `use_labels` false and no
    `explain` it is byte for byte the context-only response (no `source` fields)."""
    prediction = predictor.predict(graph, use_labels=use_labels, explain=explain)
    return {
        "nodes": node_affordances(graph, prediction),
        "rooms": room_list(graph, room_estimates(prediction)),
        "model": model_info(predictor.info),
        "warnings": merge_warnings(prediction.warnings),
    }


def plan_body(
    graph: SceneGraph,
    predictor: Predictor,
    task: str | Mapping[str, str],
    start: StartPosition | StartNode,
    options: PlanOptions,
    use_labels: bool = True,
    explain: bool = False,
    budget: WorkBudget | None = None,
) -> dict[str, Any]:
    """The POST /plan response. Raises TaskParseError, StartError or PlannerError (and
    WorkCancelled when `budget` stops the planner); with `explain`, the reasons of each
    candidate rank by their effect on the task's affordance."""
    parsed: Task = parse_task(task, predictor.taxonomy)
    prediction = predictor.predict(
        graph, use_labels=use_labels, explain=explain, focus=parsed.affordance
    )
    # A model without room-level estimates (v1) leaves the planner its independence product
    # (which says so in `room_probabilities` and a warning).
    rooms = room_estimates(prediction) if prediction.room_head else None
    plan: Plan = make_plan(
        graph,
        success_estimates(prediction),
        parsed,
        start,
        predictor.taxonomy,
        options,
        room_probabilities=None
        if rooms is None
        else {r: cats[parsed.category][parsed.affordance] for r, cats in rooms.items()},
        budget=budget,
    )
    body = plan.to_dict()
    body["warnings"] = merge_warnings(list(body.get("warnings", [])), prediction.warnings)
    body["affordances"] = node_affordances(graph, prediction, parsed.category)
    return body
