"""The jobs behind the HTTP routes and the CLI: parse a graph, estimate affordances, plan.

They raise typed domain errors; the routes and commands map them to HTTP errors or exit codes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

from model.graph.scene_graph import SceneGraph
from model.graph.types import GraphLimits
from model.interop import formats
from model.nn.observations import Observation
from model.nn.predictor import ModelInfo, Prediction, Predictor
from model.taxonomy.label_space import LabelSpace, LabelSpaces, pick_label_space
from planner import Plan, PlanOptions, StartNode, StartPosition, Task, make_plan, parse_task
from planner.limits import WorkBudget


def parse_graph(
    data: SceneGraph | Mapping[str, Any],
    limits: GraphLimits | None = None,
    labelspace: LabelSpace | str | None = None,
    configured: LabelSpaces | None = None,
) -> SceneGraph:
    """The graph of a request's JSON, in the format `formats.detect` finds (a `SceneGraph` as it
    is). Semantic-label ids are named by the graph's own labelspaces, else by the request's
    `labelspace` (inline, or a configured one by name), else by the `configured` default.
    Raises GraphTooLargeError, SceneGraphError, MissingExtraError or LabelSpaceError."""
    if isinstance(data, SceneGraph):
        return data
    read = formats.detect(data).read
    assert read is not None  # `detect` finds served formats only
    return read(data, limits, pick_label_space(labelspace, configured)).graph


def merge_warnings(*groups: list[str]) -> list[str]:
    """Concatenate warning lists, dropping repeats, keeping first-seen order."""
    return list(dict.fromkeys(w for group in groups for w in group))


RoomEstimates = dict[str, dict[str, dict[str, float]]]  # room id → {category: {affordance: P}}


def node_affordances(
    graph: SceneGraph, prediction: Prediction, category: str | None = None
) -> list[dict[str, Any]]:
    """`[{"id", "label", "category", "affordances", "success"}]` in input order (optionally of
    one category), plus `source` and `explanation` where the prediction has them."""
    success, sources, explanations = prediction.success, prediction.sources, prediction.explanations
    nodes = []
    for nid, dist in prediction.affordances.items():
        if category is not None and prediction.categories[nid] != category:
            continue
        item = {
            "id": nid,
            "label": graph.node(nid).label,
            "category": prediction.categories[nid],
            "affordances": dict(dist),
            "success": success[nid],  # read-only from here on: no copy
        }
        if nid in sources:
            item["source"] = sources[nid]
        if nid in explanations:
            item["explanation"] = explanations[nid].to_dict()
        nodes.append(item)
    return nodes


def configure_labels(predictor: Predictor, settings: Any) -> str | None:
    """Apply the label and explain settings and load the open vocabulary; None, or why not."""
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
    layers.max_lookups = settings.open_vocab_max_labels
    return layers.warm(predictor.mapping)


def open_vocabulary_status(predictor: Predictor) -> str | None:
    """Why the open vocabulary is unavailable, or None when it is loaded (it loads once: after
    `configure_labels` this only reads the outcome)."""
    return predictor.labels.warm(predictor.mapping)


def room_list(graph: SceneGraph, rooms: RoomEstimates) -> list[dict[str, Any]]:
    """`[{"id", "label", "success"}]` for every room of `rooms` (graph order)."""
    node = graph.node
    return [{"id": r, "label": node(r).label, "success": cats} for r, cats in rooms.items()]


def model_info(info: ModelInfo) -> dict[str, str]:
    return {"name": info.name, "version": info.version, "sha256": info.sha256}


def affordance_body(
    graph: SceneGraph,
    predictor: Predictor,
    use_labels: bool = True,
    explain: bool = False,
    budget: WorkBudget | None = None,
    observations: Sequence[Observation] = (),
) -> dict[str, Any]:
    """The POST /affordance response for a validated graph. Raises ObservationError or
    WorkCancelled."""
    prediction = predictor.predict(
        graph, use_labels=use_labels, explain=explain, budget=budget, observations=observations
    )
    return {
        "nodes": node_affordances(graph, prediction),
        "rooms": room_list(graph, prediction.rooms),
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
    observations: Sequence[Observation] = (),
) -> dict[str, Any]:
    """The POST /plan response. Inspected objects are known: one that affords the task is a
    certain target (P = 1), one that does not is excluded. Raises TaskParseError, StartError,
    PlannerError, ObservationError or WorkCancelled."""
    parsed: Task = parse_task(task, predictor.taxonomy)
    prediction = predictor.predict(
        graph,
        use_labels=use_labels,
        explain=explain,
        focus=parsed.affordance,
        budget=budget,
        observations=observations,
    )
    ruled_out = {
        nid for nid, seen in prediction.observed.items() if seen.get(parsed.affordance) is False
    }
    if ruled_out:
        options = replace(options, excluded=options.excluded | ruled_out)
    # A model without a room head (v1) leaves the planner its independence product.
    rooms = prediction.rooms if prediction.room_head else None
    plan: Plan = make_plan(
        graph,
        prediction.success,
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
