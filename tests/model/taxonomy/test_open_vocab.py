"""Open-vocabulary labels: nearest raw name through the shipped WordLlama embedding."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys

import pytest

from model.taxonomy.open_vocab import (
    LazyOpenVocabulary,
    OpenVocabulary,
    OpenVocabUnavailable,
    leave_one_out,
    package_root,
)
from model.taxonomy.raw_mapping import LabelSource, RawMapping, Resolution, load_raw_mapping

needs_embedding = pytest.mark.skipif(
    importlib.util.find_spec("wordllama") is None, reason="wordllama is not installed"
)


@pytest.fixture(scope="module")
def mapping() -> RawMapping:
    return load_raw_mapping()


@pytest.fixture(scope="module")
def vocab(mapping: RawMapping) -> OpenVocabulary:
    if importlib.util.find_spec("wordllama") is None:
        pytest.skip("wordllama is not installed")
    return OpenVocabulary.load(mapping)


@needs_embedding
def test_a_raw_name_matches_itself_with_its_class_and_annotation(
    vocab: OpenVocabulary, mapping: RawMapping
) -> None:
    res = vocab("Office-Chairs")
    assert res is not None and res.source is LabelSource.OPEN_VOCAB
    assert (res.cls, res.match) == ("chair", "office chair")
    assert res.similarity == pytest.approx(1.0, abs=1e-5)
    assert res.affordance == mapping.resolve("office chair").affordance


@needs_embedding
def test_free_text_resolves_to_a_near_name(vocab: OpenVocabulary) -> None:
    res = vocab("white plastic bin")
    assert res is not None and res.cls == "container_solids"
    assert res.similarity is not None and res.similarity >= vocab.threshold


@needs_embedding
def test_below_the_threshold_the_label_stays_unknown(vocab: OpenVocabulary) -> None:
    nearest = vocab.nearest("xqzt")
    assert nearest is not None and nearest.similarity < vocab.threshold
    assert vocab("xqzt") is None and vocab.match("xqzt") is None
    assert vocab("") is None and vocab.nearest("  ") is None  # no tokens


@needs_embedding
def test_a_label_nearest_to_a_drop_name_is_dropped(vocab: OpenVocabulary) -> None:
    res = vocab("brick wall")
    assert res is not None and res.source is LabelSource.DROPPED and res.cls is None
    assert res.match is not None


@needs_embedding
def test_repeated_labels_hit_the_bounded_cache(mapping: RawMapping) -> None:
    vocab = OpenVocabulary(mapping, OpenVocabulary.load(mapping).embedding, cache_size=2)
    for label in ("rolling desk seat", "rolling desk seat", "paper cup", "mug", "paper cup"):
        vocab(label)
    info = vocab.cache_info()
    # miss, hit, miss, miss (evicts the first), hit
    assert (info.hits, info.misses, info.maxsize, info.currsize) == (2, 3, 2, 2)


def test_the_threshold_must_be_a_similarity(mapping: RawMapping) -> None:
    with pytest.raises(ValueError, match="threshold"):
        OpenVocabulary(mapping, object(), threshold=1.5)  # type: ignore[arg-type]


@needs_embedding
def test_leave_one_out_meets_the_class_accuracy_goal(vocab: OpenVocabulary) -> None:
    report = leave_one_out(vocab, thresholds=[0.0, vocab.threshold])
    assert report["names"] == len(vocab.entries)
    at_threshold = report["objects"]["rows"][1]
    assert at_threshold["class_accuracy"] >= 0.8  # measured 0.823 at 84.5% coverage
    assert 0.5 < at_threshold["coverage"] < 1.0
    assert report["objects"]["majority_accuracy"] < 0.2  # container_solids, 15.4%
    assert report["all"]["rows"][1]["class_accuracy"] >= 0.8


def test_the_fallback_is_asked_only_for_unknown_labels(mapping: RawMapping) -> None:
    asked: list[str] = []

    def fallback(label: str) -> Resolution | None:
        asked.append(label)
        return Resolution("chair", LabelSource.OPEN_VOCAB, None, "seat", 0.9)

    with_fb = mapping.with_fallback(fallback)
    assert with_fb.resolve("wall").source is LabelSource.DROPPED  # the mapping says drop
    assert with_fb.resolve("office chair").source is LabelSource.RAW
    assert with_fb.resolve("chair").source is not LabelSource.OPEN_VOCAB
    assert with_fb.resolve("rolling desk seat").cls == "chair"
    assert asked == ["rolling desk seat"]
    assert mapping.resolve("rolling desk seat").source is LabelSource.UNKNOWN  # base unchanged


def test_a_missing_package_is_a_clear_error_and_no_resolution(
    mapping: RawMapping, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    with pytest.raises(OpenVocabUnavailable, match="'wordllama' package, which is not installed"):
        package_root()
    lazy = LazyOpenVocabulary(mapping)
    assert lazy("rolling desk seat") is None
    assert lazy.error is not None and "wordllama" in lazy.error and not lazy.used


@needs_embedding
@pytest.mark.skipif(shutil.which("unshare") is None, reason="no unshare(1)")
def test_it_loads_and_resolves_with_the_network_cut_off() -> None:
    code = (
        "from model.taxonomy.open_vocab import OpenVocabulary;"
        "from model.taxonomy.raw_mapping import load_raw_mapping;"
        "import socket;"
        "s = socket.socket();"
        "err = s.connect_ex(('1.1.1.1', 443));"
        "assert err != 0, 'network reachable: the test proves nothing';"
        "print(OpenVocabulary.load(load_raw_mapping())('white plastic bin').cls)"
    )
    proc = subprocess.run(
        ["unshare", "-rn", sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )
    if (
        proc.returncode != 0
        and "unshare" in proc.stderr
        and "Operation not permitted" in proc.stderr
    ):
        pytest.skip(f"user namespaces unavailable: {proc.stderr.strip()}")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "container_solids"
