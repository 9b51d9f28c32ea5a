"""Request and response bodies of the HTTP API (pydantic), with their OpenAPI examples.

The request models compose the graph types of `model.graph`: the `graph` field's schema is
generated from them (`model.graph.document.scene_graph_schema`, at the default limits) and from
`SparkDsgGraph` below. `service.api.json_body` decodes our graph shape from the request bytes
in one pass (with the configured limits) and hands these models a `SceneGraph`; a Spark-DSG
document stays a JSON object here, converted in the route. Validated with the context
`{"limits": GraphLimits}`, the start position is held to the coordinate limit too.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    PlainValidator,
    StrictBool,
    Tag,
    ValidationInfo,
    WithJsonSchema,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from model.graph.document import (
    SPARK_DSG_MARKERS,
    inline_refs,
    position_problem,
    scene_graph_schema,
)
from model.graph.scene_graph import SceneGraph
from model.graph.types import DEFAULT_LIMITS, GraphLimits
from model.interop.spark_dsg import (
    HYDRA_EXTRA,
    SPARK_DSG_HEADER,
    MissingExtraError,
    import_spark_dsg,
)
from model.paths import REPO_ROOT
from planner import Objective, PlanOptions
from planner.plan import CostWeight, MaxTargets, MinProbability
from service.pipeline import GRAPH_FORMATS, GraphFormat, detect_format

EXAMPLES_DIR = REPO_ROOT / "examples"
EXAMPLE_GRAPH_PATH = EXAMPLES_DIR / "office_floor.json"
EXAMPLE_SPARK_DSG_PATH = EXAMPLES_DIR / "hydra_office_floor.json"


def _read_example(path: Path) -> dict[str, Any] | None:
    try:
        with open(path, encoding="utf-8") as f:
            data: dict[str, Any] = json.load(f)
    except OSError:
        return None
    return data


@lru_cache(maxsize=1)
def example_graph() -> dict[str, Any] | None:
    """The README's example graph, when the source tree is present (not in an installed wheel)."""
    return _read_example(EXAMPLE_GRAPH_PATH)


@lru_cache(maxsize=1)
def example_spark_dsg() -> dict[str, Any] | None:
    """A Hydra-style graph saved by `DynamicSceneGraph.save`, when the source tree is present."""
    return _read_example(EXAMPLE_SPARK_DSG_PATH)


def _with_graph_examples(*bodies: dict[str, Any]) -> Any:
    """A `json_schema_extra` hook that adds `bodies`, each with the example graph, as examples,
    and the Spark-DSG example document to the `graph` field's Spark-DSG alternative."""

    def extra(schema: dict[str, Any]) -> None:
        graph = example_graph()
        if graph is not None:
            schema["examples"] = [{"graph": graph, **body} for body in bodies]
        dsg = example_spark_dsg()
        for alternative in schema.get("properties", {}).get("graph", {}).get("anyOf", []):
            if dsg is not None and alternative.get("title") == SparkDsgGraph.__name__:
                alternative["examples"] = [dsg]

    return extra


class SparkDsgNode(BaseModel):
    """A Spark-DSG node as saved."""

    model_config = ConfigDict(extra="allow")

    id: int = Field(description="The NodeSymbol as an integer.")
    layer: int = Field(description="2 objects, 3 places, 4 rooms, 5 buildings.")
    partition: int | None = None
    attributes: dict[str, Any] = Field(
        description="Spark-DSG node attributes; read here: `type`, `name`, `semantic_label`, "
        "`position`, `metadata`, `is_active`, `is_predicted`."
    )


_SPARK_DSG_DESCRIPTION = (
    "A Spark-DSG (Hydra) scene graph exactly as `spark_dsg.DynamicSceneGraph.save(path)` writes "
    f"a `.json` file. Recognised by its `{SPARK_DSG_HEADER}` key, or forced with "
    '`"graph_format": "spark_dsg"`. Layers OBJECTS, PLACES, ROOMS and BUILDINGS (partition 0) '
    "become object, place, room and building nodes; other layers (agents, mesh places, ...) "
    "are skipped with a warning, and a building is added when there is none. Node ids in the "
    'response are NodeSymbol strings such as `"O(12)"`. A node\'s label is its `name`, else '
    "its `semantic_label` through the layer's labelspace, mapped to a class like a detector's "
    "raw label. Parent links become `contains` edges (object → place → room, or room → "
    "object); edges within the room or place layer become `adjacent`. Conversion warnings "
    "appear in the response `warnings`. A document Spark-DSG cannot read is 422 at "
    "`body.graph`. Needs the server's optional extra "
    f"`{HYDRA_EXTRA}`; without it the request is 422 with type `missing_extra`."
)


class SparkDsgGraph(BaseModel):
    """A saved Spark-DSG document: its schema only, Spark-DSG's own loader reads it."""

    model_config = ConfigDict(
        extra="allow", json_schema_extra={"description": _SPARK_DSG_DESCRIPTION}
    )

    header: dict[str, Any] = Field(
        alias="SPARK_DSG_header",
        description="Spark-DSG's file header: `project_name` and `version`.",
    )
    nodes: list[SparkDsgNode]
    edges: list[dict[str, Any]]
    layer_names: dict[str, Any] | None = None
    metadata: dict[str, Any] | None = Field(default=None, description="Holds the labelspaces.")


def _spark_dsg_schema() -> dict[str, Any]:
    schema = SparkDsgGraph.model_json_schema(by_alias=True)
    return inline_refs(schema)


GRAPH_SCHEMA: dict[str, Any] = {
    "description": (
        "The scene graph: our own JSON shape, or a saved Spark-DSG (Hydra) document. "
        "`graph_format` says which; by default a document with a "
        f"`{SPARK_DSG_HEADER}` key is read as Spark-DSG."
    ),
    "anyOf": [scene_graph_schema(DEFAULT_LIMITS), _spark_dsg_schema()],
}


def _graph_value(value: Any) -> SceneGraph | dict[str, Any]:
    """A decoded `SceneGraph` as it is, or a JSON object (parsed later, in its format)."""
    if isinstance(value, SceneGraph | dict):
        return value
    raise PydanticCustomError("dict_type", "Input should be a valid dictionary")


GraphJson = Annotated[
    SceneGraph | dict[str, Any], PlainValidator(_graph_value), WithJsonSchema(GRAPH_SCHEMA)
]
# Numbers are strict: JSON `true` is not 1 and "0.1" is not 0.1 (an integer is a float).
FiniteFloat = Annotated[float, Field(allow_inf_nan=False, strict=True)]
NodeId = Annotated[str, Field(min_length=1, max_length=256)]

_PLANNER_DEFAULTS = PlanOptions()


class Strict(BaseModel):
    """Base for request bodies: unknown fields are errors."""

    model_config = ConfigDict(extra="forbid")


# --------------------------------------------------------------------------- requests
class GraphRequest(Strict):
    """A body with a `graph`, in our shape or Spark-DSG's (`graph_format`, default: detect).

    After validation `graph` is a `SceneGraph` (decoded from the body by `json_body`) or a JSON
    object whose `detect_format` is the effective format: a graph forced to `"scene_graph"`
    loses its top-level Spark-DSG markers (which our shape ignores anyway).
    """

    # Declared before `graph` so that the `graph` validator sees it.
    graph_format: GraphFormat | None = Field(
        default=None,
        description=(
            "How to read `graph`: `scene_graph` (our shape) or `spark_dsg` (a saved Spark-DSG "
            f"document). Omitted: `spark_dsg` when the graph has a `{SPARK_DSG_HEADER}` key."
        ),
        examples=list(GRAPH_FORMATS),
    )
    graph: GraphJson

    @field_validator("graph")
    @classmethod
    def _graph_matches_format(
        cls, graph: SceneGraph | dict[str, Any], info: ValidationInfo
    ) -> SceneGraph | dict[str, Any]:
        if "graph_format" not in info.data:  # graph_format itself was invalid
            return graph
        forced: GraphFormat | None = info.data["graph_format"]
        detected = "scene_graph" if isinstance(graph, SceneGraph) else detect_format(graph)
        if forced == "scene_graph" and detected == "spark_dsg":
            assert isinstance(graph, dict)
            return {k: v for k, v in graph.items() if k not in SPARK_DSG_MARKERS}
        if forced == "spark_dsg" and detected != "spark_dsg":
            raise PydanticCustomError(
                "graph_format_mismatch",
                "graph_format is 'spark_dsg' but the graph is not a saved Spark-DSG document: "
                f"expected an object with a '{SPARK_DSG_HEADER}' key and a 'nodes' list, as "
                "DynamicSceneGraph.save writes; omit graph_format for our own graph shape",
            )
        if detected == "spark_dsg":
            try:
                import_spark_dsg("Spark-DSG graphs (graph_format 'spark_dsg')")
            except MissingExtraError as exc:
                raise PydanticCustomError("missing_extra", str(exc)) from exc
        return graph


_USE_LABELS = Field(
    default=True,
    description=(
        "Read each object's `label` and `raw_label` beyond its class: a label that names an "
        "annotated sub-category (`office chair` → dragged, `stool` → carried or stepped) is "
        "evidence pooled with the context estimate, and a label the raw mapping does not know "
        "goes through the open vocabulary (nearest raw name by a shipped word embedding, "
        "named in `warnings`). `false`: the paper's context-only estimate, exactly as before."
    ),
)
_EXPLAIN = Field(
    default=False,
    description=(
        "Add to each estimate its `explanation`: the context nodes whose deletion would change "
        "it most (leave-one-out, `effect` = estimate with the node − without it), and what the "
        "label itself changed. Graphs over CECI_EXPLAIN_MAX_NODES nodes get 422."
    ),
)


class AffordanceRequest(GraphRequest):
    """Body of POST /affordance."""

    model_config = ConfigDict(
        json_schema_extra=_with_graph_examples({}, {"use_labels": False, "explain": True})
    )

    use_labels: bool = _USE_LABELS
    explain: bool = _EXPLAIN


class TaskSpec(Strict):
    """A task given by name: one affordance of one category (see GET /taxonomy)."""

    category: str = Field(min_length=1, max_length=100, examples=["chair"])
    affordance: str = Field(min_length=1, max_length=100, examples=["dragged"])


TaskText = Annotated[
    str,
    Field(
        min_length=1,
        max_length=500,
        description="Free text, matched against the taxonomy's task phrases, or "
        "`name:affordance` (a category, class or noun, then one of its affordances).",
        examples=["fetch a chair to drag", "towel:wet_surface"],
    ),
]


class StartIn(Strict):
    """Where the robot starts: exactly one of `node` (a room or place id) or `position`.

    From a position, the planner attaches the start to the nearest room or place.
    """

    model_config = ConfigDict(
        json_schema_extra={"oneOf": [{"required": ["node"]}, {"required": ["position"]}]}
    )

    node: NodeId | None = Field(default=None, examples=["corridor"])
    position: list[FiniteFloat] | None = Field(
        default=None,
        min_length=3,
        max_length=3,
        description="[x, y, z] in the graph's frame.",
        examples=[[0.0, 0.0, 0.0]],
    )

    @field_validator("position")
    @classmethod
    def _within_limits(
        cls, position: list[float] | None, info: ValidationInfo
    ) -> list[float] | None:
        limits = (info.context or {}).get("limits")
        if position is not None and isinstance(limits, GraphLimits):
            msg = position_problem(position, limits)
            if msg is not None:
                raise PydanticCustomError("value_invalid", msg)
        return position

    @model_validator(mode="after")
    def _exactly_one(self) -> StartIn:
        if (self.node is None) == (self.position is None):
            raise ValueError(
                "give exactly one of 'node' (a room or place id) or 'position' [x, y, z]"
            )
        return self


def _task_tag(value: Any) -> str:
    return "text" if isinstance(value, str) else "spec"


TaskIn = Annotated[
    Annotated[TaskText, Tag("text")] | Annotated[TaskSpec, Tag("spec")],
    Discriminator(_task_tag),
]


class PlanOptionsIn(Strict):
    """Planner options; each omitted field takes the planner's default."""

    max_targets: Annotated[MaxTargets, Field(le=100, strict=True)] = _PLANNER_DEFAULTS.max_targets
    min_probability: Annotated[MinProbability, Field(strict=True)] = (
        _PLANNER_DEFAULTS.min_probability
    )
    cost_weight: Annotated[CostWeight, Field(strict=True)] = _PLANNER_DEFAULTS.cost_weight
    visited: list[NodeId] = Field(
        default_factory=list,
        max_length=10_000,
        description="Rooms already searched: skipped in the room order.",
    )
    excluded: list[NodeId] = Field(
        default_factory=list,
        max_length=10_000,
        description="Objects already tried: never targets; their rooms' probabilities are "
        "conditioned on their failure.",
    )
    include_unobserved: StrictBool = Field(
        default=_PLANNER_DEFAULTS.include_unobserved,
        description="Also order rooms where no candidate object has been observed, by the "
        "model's room-level expectation (such rooms have `observed_candidates` 0).",
    )
    objective: Objective = Field(
        default=_PLANNER_DEFAULTS.objective,
        description="What the room order minimizes: `if_found`, the expected travel until "
        "success given that a room holds a suitable object; `expected`, the unconditional "
        "expected travel, which also prices the whole tour walked when none does.",
    )


class PlanRequest(GraphRequest):
    """Body of POST /plan."""

    model_config = ConfigDict(
        json_schema_extra=_with_graph_examples(
            {"task": "fetch a chair to drag", "start": {"node": "corridor"}},
            {
                "task": {"category": "container_liquids", "affordance": "hot_liquids"},
                "start": {"position": [0.0, 0.0, 0.0]},
                "options": {"max_targets": 3, "excluded": ["mug_1"]},
            },
        )
    )

    task: TaskIn
    start: StartIn
    options: PlanOptionsIn = Field(default_factory=PlanOptionsIn)
    use_labels: bool = _USE_LABELS
    explain: bool = _EXPLAIN


# -------------------------------------------------------------------------- responses
class ModelInfoOut(BaseModel):
    """Which checkpoint answered."""

    name: str = Field(examples=["ceci"])
    version: str = Field(examples=["1"])
    sha256: str = Field(description="SHA-256 of the checkpoint file.")


class ReasonOut(BaseModel):
    """A context node and what deleting it would change."""

    node: str = Field(examples=["desk_1"])
    label: str = Field(examples=["desk"])
    effect: dict[str, float] = Field(
        description="Per affordance: the estimate with the node minus the estimate without it "
        "(positive: the node raised it).",
        examples=[{"dragged": 0.12, "carried": -0.1, "stepped": -0.02}],
    )
    same: int | None = Field(
        default=None,
        description="Other nodes (same label, same parent) with exactly the same effect.",
    )


class ExplanationOut(BaseModel):
    """Why an estimate is what it is (leave-one-out deletion of context nodes)."""

    reasons: list[ReasonOut] = Field(
        description="The largest effects first (CECI_EXPLAIN_TOP_K of them); in /plan ranked "
        "by the effect on the task's affordance."
    )
    context_nodes: int = Field(description="Object nodes whose deletion was tried.")
    label_effect: dict[str, float] | None = Field(
        default=None,
        description="What the node's annotated label changed: estimate − context-only estimate.",
    )


class NodeAffordance(BaseModel):
    """One object's estimates: the affordance distribution and the success probabilities."""

    id: str = Field(examples=["chair_1"])
    label: str = Field(description="The node's label as sent.", examples=["chair"])
    category: str = Field(examples=["chair"])
    affordances: dict[str, float] = Field(
        description="The paper's per-category distribution over the category's affordances "
        "(sums to 1): how the object's use divides among them.",
        examples=[{"dragged": 0.62, "carried": 0.27, "stepped": 0.11}],
    )
    success: dict[str, float] = Field(
        description="Per affordance, P(this object affords it): independent probabilities, "
        "not a distribution (a stool can be both carried and stepped on). The planner ranks "
        "targets by these.",
        examples=[{"dragged": 0.71, "carried": 0.24, "stepped": 0.05}],
    )
    source: Literal["label", "context", "label+context"] | None = Field(
        default=None,
        description="Where the estimate came from, with `use_labels` (absent without): "
        "`label` (an annotated label naming one affordance), `label+context` (an annotation "
        "naming several, or an open-vocabulary match, pooled with the context), `context`.",
    )
    explanation: ExplanationOut | None = Field(
        default=None, description="With `explain`: the reasons for this estimate."
    )


class RoomEstimate(BaseModel):
    """One room's room-level expectation."""

    id: str = Field(examples=["office"])
    label: str = Field(examples=["room"])
    success: dict[str, dict[str, float]] = Field(
        description="{category: {affordance: P(the room holds at least one object of the "
        "category that affords it)}}, also where no such object has been observed. The "
        "planner orders rooms by these.",
        examples=[{"chair": {"dragged": 0.83, "carried": 0.41, "stepped": 0.12}}],
    )


class AffordanceResponse(BaseModel):
    """Estimates for every object whose class has a category (input order) and every room."""

    nodes: list[NodeAffordance]
    rooms: list[RoomEstimate] = Field(description="Every room of the graph, in graph order.")
    model: ModelInfoOut
    warnings: list[str] = Field(description="Non-fatal findings, e.g. unknown labels.")


class TaskOut(BaseModel):
    """The task as the planner understood it."""

    category: str = Field(examples=["chair"])
    affordance: str = Field(examples=["dragged"])
    text: str | None = Field(
        default=None, description="The free text, when given.", examples=["fetch a chair to drag"]
    )


class TargetOut(BaseModel):
    """A ranked target object."""

    id: str = Field(examples=["chair_1"])
    room: str = Field(examples=["office"])
    probability: float = Field(description="P(affordance | object).")
    travel_cost: float = Field(description="Travel cost from the start (metres with positions).")
    score: float = Field(description="Ranking score; higher first.")


class RoomVisitOut(BaseModel):
    """One room in the visit order."""

    room: str = Field(examples=["office"])
    probability: float = Field(
        description="P(the room holds an object that affords the task): the model's room-level "
        "expectation, conditioned on the excluded objects that lie in it."
    )
    arrival_cost: float = Field(description="Cumulative travel cost on arrival.")
    path: list[str] = Field(
        default_factory=list,
        description="The rooms and places travelled through from the previous stop (the node "
        "the start attached to, or the previous room) to this room, both ends included: the "
        "shortest path over `adjacent` edges that the cost measures (hops through the "
        "containment tree without positions; just `[previous, room]` without `adjacent` edges, "
        "and `[room]` for the first room from a start position then).",
        examples=[["corridor", "office"]],
    )
    observed_candidates: int = Field(
        description="Candidate objects observed in the room (reachable, not excluded); 0 for a "
        "room ordered on the expectation of unseen objects.",
        examples=[2],
    )


class UnreachableOut(BaseModel):
    """A candidate object with no path from the start, and why."""

    id: str = Field(examples=["chair_9"])
    room: str | None = Field(examples=["storage"])
    reason: str = Field(examples=["no path from start node 'corridor' to room 'storage'"])


class PlanResponse(BaseModel):
    """The planner's plan, plus the affordances of the candidate objects behind it."""

    task: TaskOut
    targets: list[TargetOut]
    room_order: list[RoomVisitOut]
    expected_cost: float = Field(
        description="Expected travel until success over the room order (travel-cost units), "
        "the whole tour counted when no room succeeds."
    )
    expected_cost_if_found: float | None = Field(
        description="Expected travel until success over the room order, given that a room "
        "succeeds (null where none can).",
        examples=[12.5],
    )
    objective: Objective = Field(
        description="What the room order minimizes (`options.objective`).",
        examples=["if_found"],
    )
    success_probability: float = Field(description="P(at least one visited object affords it).")
    method: str = Field(description="Room-order solver: exact or heuristic.", examples=["exact"])
    room_probabilities: Literal["model", "independence_product"] = Field(
        description="Where the rooms' probabilities came from: the model's room-level "
        "expectation, or the independence product 1 − Π(1 − p_i) of each room's candidates.",
        examples=["model"],
    )
    warnings: list[str]
    unreachable: list[UnreachableOut] = Field(
        description="Candidates with no path from the start (never silently dropped)."
    )
    affordances: list[NodeAffordance] = Field(
        description="Estimates for every object of the task's category, in input order."
    )


class HealthResponse(BaseModel):
    """The process is alive."""

    status: Literal["ok"] = "ok"


class ReadyResponse(BaseModel):
    """The model is loaded."""

    status: Literal["ready"] = "ready"
    model: ModelInfoOut


class CategoryOut(BaseModel):
    """One affordance category."""

    affordances: list[str] = Field(examples=[["dragged", "carried", "stepped"]])
    phrases: dict[str, list[str]] = Field(description="Example task phrases per affordance.")


class TaxonomyResponse(BaseModel):
    """What the model and planner support."""

    classes: list[str] = Field(description="The object classes a node label can name.")
    categories: dict[str, CategoryOut]


class ErrorItem(BaseModel):
    """One problem: where (`loc`, from the body root) and what."""

    loc: list[str | int] = Field(examples=[["body", "graph", "edges", 3]])
    msg: str = Field(examples=["edge 'kitchen' -> 'mug_9' (contains) refers to unknown node(s)"])
    kind: str = Field(alias="type", examples=["graph_invalid"])


class ErrorResponse(BaseModel):
    """Every error body: a list of problems."""

    detail: list[ErrorItem]


class TaskErrorResponse(ErrorResponse):
    """A task that could not be parsed, with what is supported."""

    understood: dict[str, Any] | None = Field(
        default=None, description="Task errors only: what the parser recognised."
    )
    supported: dict[str, dict[str, list[str]]] | None = Field(
        default=None, description="Task errors only: {category: {affordance: [example phrases]}}."
    )
