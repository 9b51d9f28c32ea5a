"""Known outcomes of a graph's objects: what a robot saw on inspecting them (observations) and what
their fine names say (named sub-categories)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from model.data.encoding import EncodedGraph
from model.graph.errors import Problem, ProblemsError
from model.graph.scene_graph import Layer, SceneGraph
from model.nn.estimates import Prediction
from model.nn.evidence import KnownOutcomes
from model.taxonomy.label_evidence import LabelConfig, node_evidence
from model.taxonomy.raw_mapping import RawMapping
from model.taxonomy.taxonomy import Taxonomy

OBSERVED = "observed"  # the `source` of an observed object


@dataclass(frozen=True, slots=True)
class Observation:
    """What inspecting one object showed: affordance → whether the object affords it."""

    node: str
    affords: Mapping[str, bool]


class ObservationError(ProblemsError):
    """Observations that name no object of the graph, or affordances outside its category."""

    what = "invalid observations"


def observed(
    graph: SceneGraph,
    enc: EncodedGraph,
    observations: Sequence[Observation],
    taxonomy: Taxonomy,
) -> dict[str, dict[str, bool]]:
    """node id → {affordance: afforded}, the observations checked against the graph and merged.
    Raises ObservationError naming each bad item by its position."""
    if not observations:  # the usual request: no per-node work
        return {}
    row = {nid: i for i, nid in enumerate(enc.node_ids)}
    categories = list(taxonomy.categories.values())
    out: dict[str, dict[str, bool]] = {}
    where: dict[tuple[str, str], int] = {}
    problems: list[Problem] = []
    for k, obs in enumerate(observations):
        loc = ("observations", k)
        if obs.node not in graph:
            problems.append(Problem((*loc, "node"), f"node {obs.node!r} is not in the graph"))
            continue
        layer = graph.node(obs.node).layer
        if layer is not Layer.OBJECT:
            why = f"node {obs.node!r} is in the {layer.value} layer; only objects are inspected"
            problems.append(Problem((*loc, "node"), why))
            continue
        c = int(enc.category[row[obs.node]])
        if c < 0:
            why = (
                f"object {obs.node!r} has no affordance category (its class has none or is unknown)"
            )
            problems.append(Problem((*loc, "node"), why))
            continue
        cat = categories[c]
        seen = out.setdefault(obs.node, {})
        for name, value in obs.affords.items():
            if name not in cat.affordances:
                why = (
                    f"{name!r} is not an affordance of category {cat.name!r} (object "
                    f"{obs.node!r}); expected one of {list(cat.affordances)}"
                )
                problems.append(Problem((*loc, "affords", name), why))
            elif seen.get(name, value) != value:
                first = where[(obs.node, name)]
                why = f"contradicts observations[{first}], which says {seen[name]}"
                problems.append(Problem((*loc, "affords", name), why))
            else:
                seen[name] = bool(value)
                where.setdefault((obs.node, name), k)
    if problems:
        raise ObservationError(problems)
    return {nid: v for nid, v in out.items() if v}


def known_outcomes(
    graph: SceneGraph,
    enc: EncodedGraph,
    taxonomy: Taxonomy,
    observations: Mapping[str, Mapping[str, bool]],
    mapping: RawMapping | None = None,
) -> KnownOutcomes:
    """bool [N, A] known and afforded per row of `enc`: each named object's annotation (its label
    or raw label names a sub-category through `mapping`; None: names are not read), then the
    observations on top."""
    n, a = enc.num_nodes, taxonomy.num_outputs
    out = KnownOutcomes.none(n, a)
    slices = list(taxonomy.output_slices.values())
    affordances = [tuple(c.affordances) for c in taxonomy.categories.values()]
    if mapping is not None:
        config = LabelConfig()
        seen: dict[tuple[str, str | None, str], tuple[str, ...] | None] = {}
        classes = taxonomy.classes
        node = graph.node
        for i in np.flatnonzero(enc.category >= 0).tolist():
            c, nd = int(enc.category[i]), node(enc.node_ids[i])
            key = (nd.label, nd.raw_label, classes[int(enc.labels[i])])
            if key not in seen:
                ev = node_evidence(*key, mapping, affordances[c], config)
                seen[key] = None if ev is None else ev.affordances
            names = seen[key]
            if names is not None:
                out.known[i, slices[c]] = True
                out.afforded[i, slices[c]] = [x in names for x in affordances[c]]
    if observations:
        row = {nid: i for i, nid in enumerate(enc.node_ids)}
        for nid, values in observations.items():
            i = row[nid]
            c = int(enc.category[i])
            for name, value in values.items():
                col = slices[c].start + affordances[c].index(name)
                out.known[i, col], out.afforded[i, col] = True, value
    return out


def apply_observations(
    graph: SceneGraph, prediction: Prediction, observations: Mapping[str, Mapping[str, bool]]
) -> None:
    """Fix each observed object's success to its outcome (in place), mark its source, and keep
    its room's estimate at least that."""
    for nid, values in observations.items():
        success = prediction.success[nid]
        for name, value in values.items():
            success[name] = 1.0 if value else 0.0
        prediction.sources[nid] = OBSERVED
        room = prediction.rooms.get(graph.room_of(nid) or "")
        if room is not None:
            est = room[prediction.categories[nid]]
            for name, value in values.items():
                if value:
                    est[name] = 1.0
