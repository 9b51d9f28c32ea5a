"""Request bodies of the HTTP API (pydantic), with their OpenAPI examples."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    PlainValidator,
    StrictBool,
    Tag,
    ValidationError,
    ValidationInfo,
    WithJsonSchema,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from model.graph.document import inline_refs, position_problem, scene_graph_schema
from model.graph.scene_graph import SceneGraph
from model.graph.types import DEFAULT_LIMITS, GraphLimits
from model.interop import formats
from model.interop.extras import HYDRA_EXTRA, MissingExtraError, import_extra
from model.interop.spark_dsg_io import SPARK_DSG_HEADER
from model.nn.observations import Observation
from model.taxonomy.label_space import (
    MAX_LABELS,
    MAX_NAME_CHARS,
    LabelSpace,
    LabelSpaceError,
    label_space_from_mapping,
)
from planner import Objective, PlanOptions
from planner.plan import CostWeight, MaxTargets, MinProbability
from service.api.schemas.examples import with_graph_examples

# The served formats' names (pydantic checks and documents a Literal).
FormatName = Literal[tuple(f.name for f in formats.served())]  # type: ignore[valid-type]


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
    f"A Spark-DSG (Hydra) scene graph as `DynamicSceneGraph.save` writes it, with its "
    f'`{SPARK_DSG_HEADER}` key (node ids become NodeSymbol strings such as `"O(12)"`); needs '
    f"the server's extra `{HYDRA_EXTRA}`."
)


class SparkDsgGraph(BaseModel):
    """A saved Spark-DSG document: its schema only, Spark-DSG's own loader reads it."""

    model_config = ConfigDict(
        extra="allow", json_schema_extra={"description": _SPARK_DSG_DESCRIPTION}
    )

    header: dict[str, Any] | None = Field(
        default=None,
        alias="SPARK_DSG_header",
        description="Spark-DSG's file header: `project_name` and `version` (absent in the "
        "older encoding, before Spark-DSG 1.1, which has `layer_ids` instead).",
    )
    nodes: list[SparkDsgNode]
    edges: list[dict[str, Any]]
    layer_names: dict[str, Any] | None = None
    metadata: dict[str, Any] | None = Field(default=None, description="Holds the labelspaces.")


GRAPH_SCHEMA: dict[str, Any] = {
    "description": (
        "The scene graph: our own JSON shape, or a saved Spark-DSG (Hydra) document. "
        "`graph_format` says which; by default a document with a "
        f"`{SPARK_DSG_HEADER}` key is read as Spark-DSG."
    ),
    "anyOf": [
        scene_graph_schema(DEFAULT_LIMITS),
        inline_refs(SparkDsgGraph.model_json_schema(by_alias=True)),
    ],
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


MAX_LABELSPACE_NAME = 100


def _label_space_value(value: Any) -> LabelSpace | str:
    """An inline `{id: name}` mapping as a `LabelSpace`, or the name of a configured one."""
    if isinstance(value, str):
        if not value.strip() or len(value) > MAX_LABELSPACE_NAME:
            raise PydanticCustomError(
                "labelspace_invalid",
                f"a label space name has 1 to {MAX_LABELSPACE_NAME} characters",
            )
        return value.strip()
    if isinstance(value, dict):
        try:
            return label_space_from_mapping(value, "labelspace")
        except LabelSpaceError as exc:
            raise PydanticCustomError(
                "labelspace_invalid", "{problems}", {"problems": str(exc)}
            ) from exc
    raise PydanticCustomError(
        "labelspace_type",
        "Input should be an object {semantic label id: name} or a configured label space's name",
    )


LABELSPACE_SCHEMA: dict[str, Any] = {
    "description": (
        "Names for the `semantic_label` ids of a Spark-DSG graph's objects: an object "
        '`{"5": "chair", ...}`, or the name of a label space configured with CECI_LABELSPACE '
        "(a file's name without `.yaml` and Hydra's `_label_space`). The graph's own "
        "labelspaces come first; without either, the configured default applies."
    ),
    "anyOf": [
        {
            "type": "object",
            "propertyNames": {"pattern": "^[0-9]+$"},
            "additionalProperties": {"type": "string", "minLength": 1, "maxLength": MAX_NAME_CHARS},
            "maxProperties": MAX_LABELS,
            "examples": [{"7": "chair", "12": "table", "19": "lamp"}],
        },
        {
            "type": "string",
            "minLength": 1,
            "maxLength": MAX_LABELSPACE_NAME,
            "examples": ["mpcat40"],
        },
    ],
}
LabelSpaceIn = Annotated[Any, PlainValidator(_label_space_value), WithJsonSchema(LABELSPACE_SCHEMA)]


# --------------------------------------------------------------------------- requests
class GraphRequest(Strict):
    """A body with a `graph`: after validation a `SceneGraph` or a JSON object of its format."""

    # Declared before `graph` so that the `graph` validator sees it.
    graph_format: FormatName | None = Field(  # type: ignore[valid-type]
        default=None,
        description=f"How to read `graph`; omitted: `spark_dsg` if it has `{SPARK_DSG_HEADER}`.",
        examples=[f.name for f in formats.served()],
    )
    graph: GraphJson
    labelspace: LabelSpaceIn | None = None

    @field_validator("graph")
    @classmethod
    def _graph_matches_format(
        cls, graph: SceneGraph | dict[str, Any], info: ValidationInfo
    ) -> SceneGraph | dict[str, Any]:
        if "graph_format" not in info.data:  # graph_format itself was invalid
            return graph
        name: str | None = info.data["graph_format"]
        detected = formats.DEFAULT if isinstance(graph, SceneGraph) else formats.detect(graph)
        forced = formats.get(name) if name is not None else detected
        if forced is not detected:
            if forced is formats.DEFAULT:  # read as our shape: drop what marks another format
                assert isinstance(graph, dict)
                return formats.without_markers(graph, formats.served())
            raise PydanticCustomError(
                "graph_format_mismatch",
                f"graph_format is {forced.name!r} but the graph is not {forced.expected}; "
                "omit graph_format for our own graph shape",
            )
        if detected.extra_module is not None:
            try:
                import_extra(
                    f"{detected.title} graphs (graph_format {detected.name!r})",
                    detected.extra_module,
                )
            except MissingExtraError as exc:
                raise PydanticCustomError("missing_extra", str(exc)) from exc
        if isinstance(graph, dict) and detected.name == SPARK_DSG_FORMAT:
            _check_spark_dsg_shape(graph)
        return graph


SPARK_DSG_FORMAT = "spark_dsg"


def _where(loc: tuple[str | int, ...]) -> str:
    """`nodes[0].id` for the location ("nodes", 0, "id")."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "graph"


def _check_spark_dsg_shape(graph: dict[str, Any]) -> None:
    """A 422 naming each field of a Spark-DSG document that breaks its documented schema
    (`SparkDsgGraph`, strictly: `metadata` must be an object, ids integers), before the library
    reads it."""
    try:
        SparkDsgGraph.model_validate(graph, strict=True)
    except ValidationError as exc:
        found = exc.errors(include_url=False, include_input=False)
        shown = "; ".join(f"{_where(e['loc'])}: {e['msg']}" for e in found[:5])
        more = f" (and {len(found) - 5} more)" if len(found) > 5 else ""
        raise PydanticCustomError(
            "spark_dsg_schema",
            "not a Spark-DSG document as its schema describes: {problems}",
            {"problems": shown + more},
        ) from exc


_USE_LABELS = Field(
    default=True,
    description="Pool each object's `label` with the context estimate (`false`: context only).",
)
_EXPLAIN = Field(
    default=False,
    description="Add each estimate's `explanation` (422 over CECI_EXPLAIN_MAX_NODES nodes).",
)


MAX_OBSERVATIONS = 10_000  # observations one request may carry


class ObservationIn(Strict):
    """What the robot found on inspecting one object."""

    node: NodeId = Field(description="The object's node id.")
    affords: dict[Annotated[str, Field(min_length=1, max_length=64)], StrictBool] = Field(
        min_length=1,
        max_length=16,
        description="Affordance → whether the object affords it (affordances of its category).",
        examples=[{"dragged": False, "carried": True}],
    )


def model_observations(items: list[ObservationIn]) -> list[Observation]:
    """The request's observations as the model reads them."""
    return [Observation(o.node, dict(o.affords)) for o in items]


_OBSERVATIONS: Any = Field(
    default_factory=list,
    max_length=MAX_OBSERVATIONS,
    description="Inspected objects: each fixes its object's success and informs the estimates "
    "of the others and of the rooms (422 naming the item for an unknown node, a non-object or "
    "an affordance outside its category).",
)


class AffordanceRequest(GraphRequest):
    """Body of POST /affordance."""

    model_config = ConfigDict(
        json_schema_extra=with_graph_examples({}, {"use_labels": False, "explain": True})
    )

    use_labels: bool = _USE_LABELS
    explain: bool = _EXPLAIN
    observations: list[ObservationIn] = _OBSERVATIONS


class TaskSpec(Strict):
    """A task given by name: one affordance of one category (see GET /taxonomy)."""

    category: str = Field(min_length=1, max_length=100, examples=["chair"])
    affordance: str = Field(min_length=1, max_length=100, examples=["dragged"])


TaskText = Annotated[
    str,
    Field(
        min_length=1,
        max_length=500,
        description="Free text matched against the task phrases, or `name:affordance`.",
        examples=["fetch a chair to drag", "towel:wet_surface"],
    ),
]


class StartIn(Strict):
    """Where the robot starts: a room or place `node`, or a `position` (nearest one)."""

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
        description="Objects already tried: never targets, and their failure conditions rooms.",
    )
    include_unobserved: StrictBool = Field(
        default=_PLANNER_DEFAULTS.include_unobserved,
        description="Also order rooms with no observed candidate, by the room-level expectation.",
    )
    objective: Objective = Field(
        default=_PLANNER_DEFAULTS.objective,
        description="Minimize the expected travel given a room succeeds (`if_found`) or overall "
        "(`expected`).",
    )


class PlanRequest(GraphRequest):
    """Body of POST /plan."""

    model_config = ConfigDict(
        json_schema_extra=with_graph_examples(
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
    observations: list[ObservationIn] = _OBSERVATIONS
