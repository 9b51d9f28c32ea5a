"""Label evidence, the open vocabulary and explanations, composed around a context estimate."""

from __future__ import annotations

from typing import Any, Protocol

from model.data.encoding import EncodedGraph
from model.graph.scene_graph import Layer, SceneGraph
from model.nn.estimates import Prediction
from model.nn.explain import ContextModel, ExplainConfig
from model.nn.explain import explain as explain_graph
from model.taxonomy.label_evidence import LabelConfig, apply_label_evidence
from model.taxonomy.open_vocab import DEFAULT_THRESHOLD, LazyOpenVocabulary
from model.taxonomy.raw_mapping import RawMapping


class ContextPredictor(ContextModel, Protocol):
    """What label evidence and explanations need of a predictor."""

    mapping: RawMapping

    def predict_with_encoding(
        self, graph: SceneGraph, mapping: RawMapping | None = None
    ) -> tuple[Prediction, EncodedGraph]: ...


class LabelOptions:
    """The label-evidence and explanation settings (replace `label_config` / `explain_config` to
    change them) and the open-vocabulary mapping, loaded on first use."""

    def __init__(self) -> None:
        self.label_config: LabelConfig = LabelConfig()
        self.explain_config: ExplainConfig = ExplainConfig()
        self.open_vocab_threshold = DEFAULT_THRESHOLD
        self._mapping: RawMapping | None = None
        self._vocab: Any = None

    def mapping(self, base: RawMapping) -> RawMapping:
        """`base` with the (lazily loaded) open vocabulary as its fallback."""
        if self._mapping is None:
            self._vocab = LazyOpenVocabulary(base, self.open_vocab_threshold)
            self._mapping = base.with_fallback(self._vocab)
        return self._mapping

    def warm(self, base: RawMapping) -> str | None:
        """Load the open vocabulary now; the reason it is unavailable, or None."""
        self.mapping(base)
        self._vocab.load()
        return self._vocab.error

    def predict(
        self,
        predictor: ContextPredictor,
        graph: SceneGraph,
        use_labels: bool,
        explain: bool,
        focus: str | None = None,
    ) -> Prediction:
        """`predictor`'s estimate of `graph` with label evidence (`use_labels`) and reasons
        (`explain`, ranked by affordance `focus` where a node's category has it)."""
        mapping = self.mapping(predictor.mapping) if use_labels else predictor.mapping
        prediction, enc = predictor.predict_with_encoding(graph, mapping)
        evidence: dict[str, Any] = {}
        if use_labels:
            prediction.warnings.extend(self._open_vocab_notes(graph, mapping, prediction))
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
            prediction.explanations = explain_graph(
                predictor,
                graph,
                enc,
                evidence,
                self.label_config.floor,
                self.explain_config,
                focus,
            )
        return prediction

    def _open_vocab_notes(
        self, graph: SceneGraph, mapping: RawMapping, prediction: Prediction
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
        if not vocab.used:
            return []
        found: dict[str, list[str]] = {}  # label text → the nodes it names, for matched labels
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
                    found.setdefault(str(text), []).append(n.id)
        notes = []
        for text, nodes in found.items():
            res = resolve(text)
            what = res.cls if res.cls is not None else "not an object"
            shown = ", ".join(repr(i) for i in nodes[:3]) + (" ..." if len(nodes) > 3 else "")
            notes.append(
                f"label {text!r} → {what} ({res.match}, similarity {res.similarity:.2f}) by the "
                f"open vocabulary: node(s) {shown}"
            )
        return notes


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
