"""Label evidence: the logarithmic pool of annotations with context estimates."""

from __future__ import annotations

import numpy as np
import pytest

from model.taxonomy.label_evidence import (
    LabelConfig,
    LabelEvidenceError,
    Source,
    apply_label_evidence,
    node_evidence,
    pool,
    pool_bernoulli,
)
from model.taxonomy.raw_mapping import LabelSource, RawMapping, Resolution, load_raw_mapping

CHAIR = ("dragged", "carried", "stepped")


@pytest.fixture(scope="module")
def mapping() -> RawMapping:
    return load_raw_mapping()


def test_weight_zero_keeps_the_context_and_weight_one_gives_the_annotation() -> None:
    ctx = np.array([0.2, 0.5, 0.3])
    ann = np.array([0.0, 0.5, 0.5])
    assert np.allclose(pool(ctx, ann, np.asarray(0.0), 1e-3), ctx)
    assert np.allclose(pool(ctx, ann, np.asarray(1.0), 1e-3), ann, atol=2e-3)


def test_a_single_affordance_annotation_wins_whatever_the_context() -> None:
    ctx = np.array([[1e-8, 0.5, 0.5 - 1e-8], [0.01, 0.98, 0.01], [0.9, 0.05, 0.05]])
    out = pool(ctx, np.tile([1.0, 0.0, 0.0], (3, 1)), np.full(3, 0.9), 1e-3)
    assert out[:, 0].min() >= 0.9
    assert np.allclose(out.sum(axis=1), 1.0)


def test_a_two_affordance_annotation_leaves_the_split_to_the_context() -> None:
    kitchen, landing = np.array([0.05, 0.8, 0.15]), np.array([0.05, 0.15, 0.8])
    ann = np.array([0.0, 0.5, 0.5])
    a, b = (pool(c, ann, np.asarray(0.9), 1e-3) for c in (kitchen, landing))
    assert a[0] < 0.01 and b[0] < 0.01  # never dragged: the stool's annotation says so
    assert a[1] > a[2] and b[2] > b[1]  # the context still tilts carried vs stepped
    assert abs(a[1] - 0.5) < 0.1  # but only a little, at w = 0.9


def test_success_probabilities_are_pooled_per_affordance() -> None:
    s = np.array([0.1, 0.6, 0.3])
    out = pool_bernoulli(s, np.array([True, False, False]), np.asarray(0.9), 1e-3)
    assert out[0] > 0.9 and out[1] < 0.05 and out[2] < 0.05
    assert np.allclose(pool_bernoulli(s, np.array([True, False, False]), np.asarray(0.0), 1e-3), s)


def test_the_label_comes_first_then_the_raw_label(mapping: RawMapping) -> None:
    cfg = LabelConfig()
    ev = node_evidence("stool", "office chair", "chair", mapping, CHAIR, cfg)
    assert ev is not None and ev.name == "stool" and ev.affordances == ("carried", "stepped")
    assert ev.source is Source.BOTH
    ev = node_evidence("chair", "office chair", "chair", mapping, CHAIR, cfg)
    assert ev is not None and ev.affordances == ("dragged",) and ev.source is Source.LABEL
    assert ev.weight == cfg.weight
    assert node_evidence("chair", None, "chair", mapping, CHAIR, cfg) is None  # plain chair
    assert node_evidence("chair", "towel", "chair", mapping, CHAIR, cfg) is None  # other class


def test_a_mapped_name_wins_over_an_open_vocabulary_match(mapping: RawMapping) -> None:
    def fallback(label: str) -> Resolution | None:
        return Resolution("chair", LabelSource.OPEN_VOCAB, (0.0, 1.0, 0.0), "dining chair", 0.8)

    fb = mapping.with_fallback(fallback)
    cfg = LabelConfig(open_vocab_weight=0.4)
    ev = node_evidence("rolling seat", "office chair", "chair", fb, CHAIR, cfg)
    assert ev is not None and ev.name == "office chair" and ev.similarity is None
    ev = node_evidence("rolling seat", None, "chair", fb, CHAIR, cfg)
    assert ev is not None and (ev.name, ev.similarity, ev.weight) == ("dining chair", 0.8, 0.4)
    assert ev.source is Source.BOTH  # an open-vocabulary match never decides alone


def test_apply_pools_only_annotated_nodes_in_place(mapping: RawMapping) -> None:
    ctx = {"dragged": 0.05, "carried": 0.6, "stepped": 0.35}
    affs = {"a": dict(ctx), "b": dict(ctx), "c": dict(ctx)}
    labels = {
        "a": ("chair", "office chair", "chair"),
        "b": ("chair", None, "chair"),
        "c": ("office chair", None, "chair"),
    }
    success = {"a": {"dragged": 0.1, "carried": 0.5, "stepped": 0.4}}
    result = apply_label_evidence(affs, labels, mapping, LabelConfig(), success)
    assert result.sources == {"a": "label", "b": "context", "c": "label"}
    assert affs["b"] == ctx  # untouched, exactly
    assert affs["a"]["dragged"] >= 0.9 and affs["a"] == affs["c"]
    assert list(affs["a"]) == list(ctx)
    assert success["a"]["dragged"] > 0.9 and success["a"]["carried"] < 0.05
    assert set(result.evidence) == {"a", "c"}


def test_settings_are_checked() -> None:
    with pytest.raises(LabelEvidenceError, match=r"weight=1\.5"):
        LabelConfig(weight=1.5)
    with pytest.raises(LabelEvidenceError, match="floor"):
        LabelConfig(floor=0.0)
