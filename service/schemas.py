"""Request and response bodies of the HTTP API (pydantic), with their OpenAPI examples.

The `graph` field is a plain JSON object here: `model.scene_graph.SceneGraph.from_dict` validates
it, so that errors name node ids and edges. Its documented schema is `SCENE_GRAPH_SCHEMA`.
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
    WithJsonSchema,
    model_validator,
)

from model.scene_graph import Layer, Relation
from planner import PlanOptions

EXAMPLE_GRAPH_PATH = Path(__file__).resolve().parent.parent / "examples" / "office_floor.json"


@lru_cache(maxsize=1)
def example_graph() -> dict[str, Any] | None:
    """The README's example graph, when the source tree is present (not in an installed wheel)."""
    try:
        with open(EXAMPLE_GRAPH_PATH, encoding="utf-8") as f:
            data: dict[str, Any] = json.load(f)
    except OSError:
        return None
    return data


def _with_graph_examples(*bodies: dict[str, Any]) -> Any:
    """A `json_schema_extra` hook that adds `bodies`, each with the example graph, as examples."""

    def extra(schema: dict[str, Any]) -> None:
        graph = example_graph()
        if graph is not None:
            schema["examples"] = [{"graph": graph, **body} for body in bodies]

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

GraphJson = Annotated[dict[str, Any], WithJsonSchema(SCENE_GRAPH_SCHEMA)]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
NodeId = Annotated[str, Field(min_length=1, max_length=256)]

_PLANNER_DEFAULTS = PlanOptions()


class Strict(BaseModel):
    """Base for request bodies: unknown fields are errors."""

    model_config = ConfigDict(extra="forbid")


# --------------------------------------------------------------------------- requests
class AffordanceRequest(Strict):
    """Body of POST /affordance."""

    model_config = ConfigDict(json_schema_extra=_with_graph_examples({}))

    graph: GraphJson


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


class PlanRequest(Strict):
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

    graph: GraphJson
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
