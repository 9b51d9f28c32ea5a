"""The predictor's optional layers (issue 13): label evidence, the open vocabulary, explanations.

`Predictor.predict(graph, use_labels=..., explain=...)` hands over to `LabelLayers.predict`,
which encodes with the open-vocabulary mapping, pools annotated labels into the context
estimate (`model.taxonomy.label_evidence`) and adds leave-one-out reasons (`model.nn.explain`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from model.graph.scene_graph import Layer, SceneGraph
from model.taxonomy.raw_mapping import RawMapping

if TYPE_CHECKING:
    from model.nn.explain import ExplainConfig
    from model.nn.predictor import Prediction, Predictor
    from model.taxonomy.label_evidence import LabelConfig


class LabelLayers:
    """The predictor's optional layers, set up on first use: the open-vocabulary mapping, the
    label-evidence and explanation settings (replace `label_config` / `explain_config` to
    change them)."""

    def __init__(self) -> None:
        from model.nn.explain import ExplainConfig
        from model.taxonomy.label_evidence import LabelConfig
        from model.taxonomy.open_vocab import DEFAULT_THRESHOLD

        self.label_config: LabelConfig = LabelConfig()
        self.explain_config: ExplainConfig = ExplainConfig()
        self.open_vocab_threshold = DEFAULT_THRESHOLD
        self._mapping: RawMapping | None = None
        self._vocab: Any = None

    def mapping(self, base: RawMapping) -> RawMapping:
        """`base` with the (lazily loaded) open vocabulary as its fallback."""
        if self._mapping is None:
            from model.taxonomy.open_vocab import LazyOpenVocabulary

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
        predictor: Predictor,
        graph: SceneGraph,
        use_labels: bool,
        explain: bool,
        focus: str | None = None,
    ) -> Prediction:
        from model.taxonomy.label_evidence import apply_label_evidence

        mapping = self.mapping(predictor.mapping) if use_labels else predictor.mapping
        prediction, enc = predictor._predict(graph, mapping)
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
            from model.nn.explain import explain as explain_graph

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
    """Keep each room's estimate at least its objects' pooled success (in place), as
    `model.nn.predictor.bound_rooms_by_objects` does for the context estimates."""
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
