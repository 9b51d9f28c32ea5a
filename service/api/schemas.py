"""Request and response bodies of the HTTP API (pydantic), with their OpenAPI examples.

The `graph` field is a plain JSON object here: `service.pipeline.parse_graph` validates it, so that
errors name node ids and edges. It is our own shape (`SCENE_GRAPH_SCHEMA`) or a saved Spark-DSG
document (`SPARK_DSG_SCHEMA`), chosen by the optional `graph_format` field or detected; the request
models check here that the two agree, so that the routes' `parse_graph(body.graph)` detects the
same format.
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
    Tag,
    ValidationInfo,
    WithJsonSchema,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from model.graph.scene_graph import Layer, Relation
from model.interop.spark_dsg import (
    HYDRA_EXTRA,
    SPARK_DSG_HEADER,
    MissingExtraError,
    import_spark_dsg,
)
from model.paths import REPO_ROOT
from planner import PlanOptions
from service.pipeline import GRAPH_FORMATS, GraphFormat, detect_format

EXAMPLES_DIR = REPO_ROOT / "examples"
EXAMPLE_GRAPH_PATH = EXAMPLES_DIR / "office_floor.json"
EXAMPLE_SPARK_DSG_PATH = EXAMPLES_DIR / "hydra_office_floor.json"
# Top-level keys that make `detect_format` say "spark_dsg"; `SceneGraph.from_dict` ignores them.
_SPARK_DSG_MARKERS = (SPARK_DSG_HEADER, "layer_ids")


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
            if dsg is not None and alternative.get("title") == SPARK_DSG_SCHEMA["title"]:
                alternative["examples"] = [dsg]

    return extra


_POSITION_SCHEMA: dict[str, Any] = {
    "type": "array",
    "items": {"type": "number"},
    "minItems": 3,
    "maxItems": 3,
    "description": "[x, y, z] in metres, in the map frame.",
}

SCENE_GRAPH_SCHEMA: dict[str, Any] = {
    "title": "SceneGraph",
    "type": "object",
    "description": (
        "A building → room → (place →) object graph. `contains` edges run parent to child; "
        "`adjacent` edges join two rooms or two places that a robot can travel between. "
        "Validated as a whole: every problem is reported, naming the node id or edge."
    ),
    "required": ["nodes"],
    "properties": {
        "nodes": {
            "type": "array",
            "minItems": 1,
            "items": {
                "type": "object",
                "required": ["id", "layer", "label"],
                "properties": {
                    "id": {"type": "string", "minLength": 1},
                    "layer": {"type": "string", "enum": [v.value for v in Layer]},
                    "label": {
                        "type": "string",
                        "minLength": 1,
                        "description": "Coarse class for objects (see GET /taxonomy); free for "
                        "rooms.",
                    },
                    "position": _POSITION_SCHEMA,
                    "raw_label": {"type": "string", "description": "The detector's own name."},
                    "metadata": {"type": "object"},
                },
            },
        },
        "edges": {
            "type": "array",
            "items": {
                "type": "object",
                "required": ["source", "target"],
                "properties": {
                    "source": {"type": "string", "minLength": 1},
                    "target": {"type": "string", "minLength": 1},
                    "relation": {
                        "type": "string",
                        "enum": [v.value for v in Relation],
                        "default": Relation.CONTAINS.value,
                    },
                },
            },
        },
        "metadata": {"type": "object"},
    },
}

SPARK_DSG_SCHEMA: dict[str, Any] = {
    "title": "SparkDsgGraph",
    "type": "object",
    "description": (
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
    ),
    "required": [SPARK_DSG_HEADER, "nodes", "edges"],
    "properties": {
        SPARK_DSG_HEADER: {
            "type": "object",
            "description": "Spark-DSG's file header: `project_name` and `version`.",
        },
        "nodes": {
            "type": "array",
            "items": {
                "type": "object",
                "required": ["id", "layer", "attributes"],
                "properties": {
                    "id": {"type": "integer", "description": "The NodeSymbol as an integer."},
                    "layer": {
                        "type": "integer",
                        "description": "2 objects, 3 places, 4 rooms, 5 buildings.",
                    },
                    "partition": {"type": "integer"},
                    "attributes": {
                        "type": "object",
                        "description": "Spark-DSG node attributes; read here: `type`, `name`, "
                        "`semantic_label`, `position`, `metadata`, `is_active`, `is_predicted`.",
                    },
                },
            },
        },
        "edges": {"type": "array", "items": {"type": "object"}},
        "layer_names": {"type": "object"},
        "metadata": {"type": "object", "description": "Holds the labelspaces."},
    },
}
GRAPH_SCHEMA: dict[str, Any] = {
    "description": (
        "The scene graph: our own JSON shape, or a saved Spark-DSG (Hydra) document. "
        "`graph_format` says which; by default a document with a "
        f"`{SPARK_DSG_HEADER}` key is read as Spark-DSG."
    ),
    "anyOf": [SCENE_GRAPH_SCHEMA, SPARK_DSG_SCHEMA],
}

GraphJson = Annotated[dict[str, Any], WithJsonSchema(GRAPH_SCHEMA)]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
NodeId = Annotated[str, Field(min_length=1, max_length=256)]

_PLANNER_DEFAULTS = PlanOptions()


class Strict(BaseModel):
    """Base for request bodies: unknown fields are errors."""

    model_config = ConfigDict(extra="forbid")


# --------------------------------------------------------------------------- requests
class GraphRequest(Strict):
    """A body with a `graph`, in our shape or Spark-DSG's (`graph_format`, default: detect).

    After validation `detect_format(graph)` equals the effective format: a graph forced to
    `"scene_graph"` loses its top-level Spark-DSG markers (which our parser ignores anyway).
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
    def _graph_matches_format(cls, graph: dict[str, Any], info: ValidationInfo) -> dict[str, Any]:
        if "graph_format" not in info.data:  # graph_format itself was invalid
            return graph
        forced: GraphFormat | None = info.data["graph_format"]
        detected = detect_format(graph)
        if forced == "scene_graph" and detected == "spark_dsg":
            return {k: v for k, v in graph.items() if k not in _SPARK_DSG_MARKERS}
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


class AffordanceRequest(GraphRequest):
    """Body of POST /affordance."""

    model_config = ConfigDict(json_schema_extra=_with_graph_examples({}))


class TaskSpec(Strict):
    """A task given by name: one affordance of one category (see GET /taxonomy)."""

    category: str = Field(min_length=1, max_length=100, examples=["chair"])
    affordance: str = Field(min_length=1, max_length=100, examples=["dragged"])


TaskText = Annotated[
    str,
    Field(
        min_length=1,
        max_length=500,
        description="Free text, matched against the taxonomy's task phrases.",
        examples=["fetch a chair to drag"],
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

    max_targets: int = Field(
        default=_PLANNER_DEFAULTS.max_targets, ge=1, le=100, description="Ranked targets returned."
    )
    min_probability: FiniteFloat = Field(
        default=_PLANNER_DEFAULTS.min_probability,
        ge=0.0,
        le=1.0,
        description="Objects whose task probability is below this are not candidates.",
    )
    cost_weight: FiniteFloat = Field(
        default=_PLANNER_DEFAULTS.cost_weight,
        ge=0.0,
        description="w in score = p / (1 + w·travel_cost); travel cost is in metres when the "
        "graph has positions.",
    )
    visited: list[NodeId] = Field(
        default_factory=list,
        max_length=10_000,
        description="Rooms already searched: skipped in the room order.",
    )
    excluded: list[NodeId] = Field(
        default_factory=list,
        max_length=10_000,
        description="Objects already tried: never targets.",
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


# -------------------------------------------------------------------------- responses
class ModelInfoOut(BaseModel):
    """Which checkpoint answered."""

    name: str = Field(examples=["ceci"])
    version: str = Field(examples=["1"])
    sha256: str = Field(description="SHA-256 of the checkpoint file.")


class NodeAffordance(BaseModel):
    """One object's affordance distribution (probabilities sum to 1)."""

    id: str = Field(examples=["chair_1"])
    label: str = Field(description="The node's label as sent.", examples=["chair"])
    category: str = Field(examples=["chair"])
    affordances: dict[str, float] = Field(
        examples=[{"dragged": 0.62, "carried": 0.27, "stepped": 0.11}]
    )


class AffordanceResponse(BaseModel):
    """Affordances of every object whose class has a category, in input order."""

    nodes: list[NodeAffordance]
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
    probability: float = Field(description="P(the room holds an object that affords the task).")
    arrival_cost: float = Field(description="Cumulative travel cost on arrival.")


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
        description="Expected travel until success over the room order (travel-cost units)."
    )
    success_probability: float = Field(description="P(at least one visited object affords it).")
    method: str = Field(description="Room-order solver: exact or heuristic.", examples=["exact"])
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
