"""Response bodies of the HTTP API (pydantic), errors included, for the OpenAPI document."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field

from planner import Objective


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
        description="Per affordance: the estimate with the node − without it.",
        examples=[{"dragged": 0.12, "carried": -0.1, "stepped": -0.02}],
    )
    same: int | None = Field(
        default=None,
        description="Other nodes (same label, same parent) with exactly the same effect.",
    )


class ExplanationOut(BaseModel):
    """Why an estimate is what it is (leave-one-out deletion of context nodes)."""

    reasons: list[ReasonOut] = Field(
        description="The CECI_EXPLAIN_TOP_K largest effects (in /plan on the task's affordance)."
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
        description="The distribution over the category's affordances (sums to 1).",
        examples=[{"dragged": 0.62, "carried": 0.27, "stepped": 0.11}],
    )
    success: dict[str, float] = Field(
        description="Per affordance, P(the object affords it); independent, not a distribution.",
        examples=[{"dragged": 0.71, "carried": 0.24, "stepped": 0.05}],
    )
    source: Literal["label", "context", "label+context", "observed"] | None = Field(
        default=None,
        description="With `use_labels`: whether the label, the context or both gave the estimate; "
        "`observed` for an object of the request's `observations` (its observed affordances are "
        "0 or 1).",
    )
    explanation: ExplanationOut | None = Field(
        default=None, description="With `explain`: the reasons for this estimate."
    )


class RoomEstimate(BaseModel):
    """One room's room-level expectation."""

    id: str = Field(examples=["office"])
    label: str = Field(examples=["room"])
    success: dict[str, dict[str, float]] = Field(
        description="{category: {affordance: P(the room holds an object that affords it)}}.",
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
        description="P(the room holds an object that affords the task), given the excluded ones."
    )
    arrival_cost: float = Field(description="Cumulative travel cost on arrival.")
    path: list[str] = Field(
        default_factory=list,
        description="The nodes travelled from the previous stop to this room, both ends "
        "included: the path the cost measures.",
        examples=[["corridor", "office"]],
    )
    observed_candidates: int = Field(
        description="Reachable, not excluded candidate objects observed in the room.",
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
        description="Expected travel until success, the whole tour when none succeeds."
    )
    expected_cost_if_found: float | None = Field(
        description="Expected travel until success, given a room succeeds (null if none can).",
        examples=[12.5],
    )
    objective: Objective = Field(
        description="What the room order minimizes (`options.objective`).",
        examples=["if_found"],
    )
    success_probability: float = Field(description="P(at least one visited object affords it).")
    method: str = Field(description="Room-order solver: exact or heuristic.", examples=["exact"])
    room_probabilities: Literal["model", "independence_product"] = Field(
        description="The model's room-level expectation, or 1 − Π(1 − p_i) of the candidates.",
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


class OpenVocabularyOut(BaseModel):
    """Whether labels outside the raw mapping are matched by the open vocabulary."""

    available: bool
    reason: str | None = Field(
        default=None, description="Why it is unavailable; those labels then stay `unknown`."
    )


class ReadyResponse(BaseModel):
    """The model is loaded."""

    status: Literal["ready"] = "ready"
    model: ModelInfoOut
    open_vocabulary: OpenVocabularyOut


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
