"""Open-vocabulary lookups in batches: one embedding and one matrix product per `LOOKUP_BATCH`
labels, the same answers as one at a time, a bounded cache, and a budget checked between
batches."""

from __future__ import annotations

import importlib.util
import threading
from typing import Any

import pytest

from model.taxonomy import open_vocab
from model.taxonomy.open_vocab import LOOKUP_BATCH, OpenVocabulary
from model.taxonomy.raw_mapping import RawMapping, load_raw_mapping
from model.work_budget import WorkBudget, WorkCancelled

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("wordllama") is None, reason="wordllama is not installed"
)
LABELS = ["rolling desk seat", "white plastic bin", "brick wall", "xqzt", "", "paper cup"]


@pytest.fixture(scope="module")
def mapping() -> RawMapping:
    return load_raw_mapping()


@pytest.fixture(scope="module")
def shared(mapping: RawMapping) -> OpenVocabulary:
    return OpenVocabulary.load(mapping)


def _fresh(shared: OpenVocabulary, cache_size: int = 4096) -> OpenVocabulary:
    return OpenVocabulary(shared.mapping, shared.embedding, cache_size=cache_size)


class _Counting:
    """An embedding that counts its calls and the texts of each."""

    def __init__(self, inner: Any):
        self.inner, self.dim, self.calls = inner, inner.dim, []

    def embed(self, texts: Any) -> Any:
        self.calls.append(len(texts))
        return self.inner.embed(texts)


def test_a_batch_gives_the_answers_of_single_lookups(shared: OpenVocabulary) -> None:
    batch = _fresh(shared).lookup(LABELS)
    for label in LABELS:
        single = _fresh(shared).lookup([label])[label]
        got = batch[label]
        assert (got[1] is None) == (single[1] is None), label
        if got[1] is not None and single[1] is not None:
            assert (got[1].cls, got[1].match) == (single[1].cls, single[1].match)
            assert got[1].similarity == pytest.approx(single[1].similarity, abs=1e-5)


def test_one_embedding_per_batch_of_distinct_misses(shared: OpenVocabulary) -> None:
    vocab = _fresh(shared)
    counting = _Counting(shared.embedding)
    vocab.embedding = counting
    labels = [f"made up thing {i}" for i in range(LOOKUP_BATCH * 2 + 3)]
    vocab.lookup(labels + labels[:10])  # repeats are looked up once
    assert counting.calls == [LOOKUP_BATCH, LOOKUP_BATCH, 3]
    vocab.lookup(labels[:50])  # cached now
    assert len(counting.calls) == 3
    info = vocab.cache_info()
    assert (info.hits, info.misses) == (50, len(labels))


def test_the_cache_stays_bounded(shared: OpenVocabulary) -> None:
    vocab = _fresh(shared, cache_size=100)
    vocab.lookup([f"label number {i}" for i in range(1000)])
    assert vocab.cache_info().currsize == 100
    assert vocab.cached("label number 999") and not vocab.cached("label number 0")


def test_a_cancelled_budget_stops_the_lookups_between_batches(
    shared: OpenVocabulary, monkeypatch: pytest.MonkeyPatch
) -> None:
    vocab = _fresh(shared)
    budget = WorkBudget(cancel=threading.Event())
    real = vocab._resolve
    batches: list[int] = []

    def resolve_then_cancel(labels: Any) -> Any:
        batches.append(len(labels))
        budget.cancel.set()  # type: ignore[union-attr]  # the caller gave up meanwhile
        return real(labels)

    monkeypatch.setattr(vocab, "_resolve", resolve_then_cancel)
    labels = [f"another made up thing {i}" for i in range(LOOKUP_BATCH * 5)]
    with pytest.raises(WorkCancelled):
        vocab.lookup(labels, budget)
    assert batches == [LOOKUP_BATCH]  # the batch under way finished; no other began
    assert open_vocab.LOOKUP_BATCH == LOOKUP_BATCH
