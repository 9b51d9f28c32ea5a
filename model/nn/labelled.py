"""Label evidence, the open vocabulary and explanations, composed around a context estimate.

A request's unknown labels are looked up in one batch before encoding (at most `MAX_LOOKUPS`
distinct ones; the rest stay unknown, with a warning), and every stage checks its `WorkBudget`.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any, Protocol

from model.data.encoding import EncodedGraph
from model.graph.scene_graph import Layer, SceneGraph
from model.nn.estimates import Prediction
from model.nn.explain import ContextModel, ExplainConfig
from model.nn.explain import explain as explain_graph
from model.nn.observations import Observation, known_outcomes
from model.taxonomy.label_evidence import LabelConfig, apply_label_evidence
from model.taxonomy.open_vocab import DEFAULT_THRESHOLD, Found, LazyOpenVocabulary
from model.taxonomy.raw_mapping import LabelSource, RawMapping, Resolution
from model.work_budget import WorkBudget
from model.work_budget import check as check_budget

MAX_LOOKUPS = 4096  # distinct labels one request may send to the open vocabulary


class ContextPredictor(ContextModel, Protocol):
    """What label evidence and explanations need of a predictor."""

    mapping: RawMapping

    @property
    def reads_evidence(self) -> bool: ...

    def predict_with_encoding(
        self,
        graph: SceneGraph,
        mapping: RawMapping | None = None,
        *,
        observations: Sequence[Observation] = (),
        named: bool = False,
    ) -> tuple[Prediction, EncodedGraph]: ...


class LabelOptions:
    """The label-evidence and explanation settings (replace `label_config` / `explain_config` to
    change them) and the open-vocabulary mapping, loaded on first use."""

    def __init__(self) -> None:
        self.label_config: LabelConfig = LabelConfig()
        self.explain_config: ExplainConfig = ExplainConfig()
        self.open_vocab_threshold = DEFAULT_THRESHOLD
        self.max_lookups = MAX_LOOKUPS
        self._vocab: LazyOpenVocabulary | None = None

    def vocabulary(self, base: RawMapping) -> LazyOpenVocabulary:
        """The open vocabulary over `base` (loaded on first use)."""
        if self._vocab is None:
            self._vocab = LazyOpenVocabulary(base, self.open_vocab_threshold)
        return self._vocab

    def warm(self, base: RawMapping) -> str | None:
        """Load the open vocabulary now; the reason it is unavailable, or None."""
        vocab = self.vocabulary(base)
        vocab.load()
        return vocab.error

    def needs_lookups(self, base: RawMapping, graph: SceneGraph) -> bool:
        """Whether reading `graph`'s labels would ask the open vocabulary for a label it has not
        looked up yet (work that grows with the input)."""
        vocab = self.vocabulary(base).load()
        if vocab is None:
            return False
        return any(not vocab.cached(t) for t in _unknown_labels(base, graph))

    def request_mapping(
        self, base: RawMapping, graph: SceneGraph, budget: WorkBudget | None = None
    ) -> tuple[RawMapping, dict[str, Found], list[str]]:
        """`base` with a fallback holding the open vocabulary's answers for `graph`'s unknown
        labels (looked up in one batch, at most `max_lookups`), those answers, and warnings."""
        vocab = self.vocabulary(base).load()
        if vocab is None:
            return base, {}, []
        unknown = list(_unknown_labels(base, graph))
        notes = []
        if len(unknown) > self.max_lookups:
            notes.append(
                f"{len(unknown) - self.max_lookups:,} label(s) stay unknown: the open vocabulary "
                f"looks up at most {self.max_lookups:,} distinct labels per request"
            )
            unknown = unknown[: self.max_lookups]
        found = vocab.lookup(unknown, budget)

        def fallback(label: str) -> Resolution | None:
            hit = found.get(label)
            return hit[1] if hit is not None else None

        return base.with_fallback(fallback), found, notes

    def predict(
        self,
        predictor: ContextPredictor,
        graph: SceneGraph,
        use_labels: bool,
        explain: bool,
        focus: str | None = None,
        budget: WorkBudget | None = None,
        *,
        observations: Sequence[Observation] = (),
    ) -> Prediction:
        """`predictor`'s estimate of `graph` with label evidence (`use_labels`) and reasons
        (`explain`, ranked by affordance `focus` where a node's category has it). Raises
        WorkCancelled when `budget` stops it (checked between stages and label batches)."""
        check_budget(budget)
        mapping, found, notes = predictor.mapping, dict[str, Found](), list[str]()
        if use_labels:
            mapping, found, notes = self.request_mapping(predictor.mapping, graph, budget)
        check_budget(budget)
        prediction, enc = predictor.predict_with_encoding(
            graph, mapping, observations=observations, named=use_labels
        )
        check_budget(budget)
        evidence: dict[str, Any] = {}
        if use_labels:
            prediction.warnings.extend(notes)
            prediction.warnings.extend(self._open_vocab_notes(graph, mapping, found, prediction))
            node = graph.node
            labels = {
                nid: (n.label, n.raw_label, prediction.classes[nid])
                for nid in prediction.affordances
                for n in (node(nid),)
            }
            result = apply_label_evidence(
                prediction.affordances,
                labels,
                mapping,
                self.label_config,
                prediction.success,  # pooled per affordance, in place
            )
            prediction.sources = result.sources
            evidence = result.evidence
            _raise_rooms(graph, prediction)
        if explain:
            check_budget(budget)
            outcomes = None
            if predictor.reads_evidence:
                by_name = mapping if use_labels else None
                outcomes = known_outcomes(
                    graph, enc, predictor.taxonomy, prediction.observed, by_name
                )
            prediction.explanations = explain_graph(
                predictor,
                graph,
                enc,
                evidence,
                self.label_config.floor,
                self.explain_config,
                focus,
                outcomes,
            )
            check_budget(budget)
        return prediction

    def _open_vocab_notes(
        self,
        graph: SceneGraph,
        mapping: RawMapping,
        found: dict[str, Found],
        prediction: Prediction,
    ) -> list[str]:
        """What the open vocabulary resolved in this graph, and why it could not, if so."""
        vocab = self._vocab
        if vocab is None:
            return []
        if vocab.error is not None:
            unknown = [w for w in prediction.warnings if "is unknown" in w]
            if unknown:
                return [f"open-vocabulary labels are off: {vocab.error}"]
            return []
        if not any(res is not None for _, res in found.values()):
            return []
        named: dict[str, list[str]] = {}  # label text → the nodes it names, for matched labels
        known: dict[str | None, bool] = {None: False}
        resolve = mapping.resolve
        for n in graph.nodes:
            if n.layer is not Layer.OBJECT:
                continue
            for text in (n.label, n.raw_label):
                hit = known.get(text)
                if hit is None:
                    assert text is not None
                    hit = known[text] = resolve(text).similarity is not None
                if hit:
                    named.setdefault(str(text), []).append(n.id)
        notes = []
        for text, nodes in named.items():
            res = resolve(text)
            what = res.cls if res.cls is not None else "not an object"
            shown = ", ".join(repr(i) for i in nodes[:3]) + (" ..." if len(nodes) > 3 else "")
            notes.append(
                f"label {text!r} → {what} ({res.match}, similarity {res.similarity:.2f}) by the "
                f"open vocabulary: node(s) {shown}"
            )
        return notes


def _unknown_labels(base: RawMapping, graph: SceneGraph) -> Iterator[str]:
    """The distinct labels and raw labels of `graph`'s objects that `base` does not know."""
    seen: set[str] = set()
    resolve, unknown = base.resolve, LabelSource.UNKNOWN
    for n in graph.nodes:
        if n.layer is not Layer.OBJECT:
            continue
        for text in (n.label, n.raw_label):
            if text and text not in seen:
                seen.add(text)
                if resolve(text).source is unknown:
                    yield text


def _raise_rooms(graph: SceneGraph, prediction: Prediction) -> None:
    """Keep each room's estimate at least its objects' pooled success (in place), as the
    predictor does for the context estimates."""
    rooms, success, categories = prediction.rooms, prediction.success, prediction.categories
    for nid, source in prediction.sources.items():
        if source == "context":
            continue
        room = rooms.get(graph.room_of(nid) or "")
        if room is None:
            continue
        est = room[categories[nid]]
        for a, p in success[nid].items():
            if p > est[a]:
                est[a] = p
