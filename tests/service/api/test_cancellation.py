"""A 504 stops the label work it timed out: the open-vocabulary lookups end within one batch of
the cancel, and the one slot is free for the next request, which is served (not shed)."""

from __future__ import annotations

import importlib.util
import time
from typing import Any

import pytest
from fastapi.testclient import TestClient

from model.taxonomy.open_vocab import LOOKUP_BATCH, StaticEmbedding
from service.api.app import create_app
from tests.service.support import make_settings

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("wordllama") is None, reason="wordllama is not installed"
)
BATCHES = 40  # batches of made-up labels in the slow request
SLOW_BATCH_S = 0.2  # each batch made this slow: the whole lookup takes several seconds


def _unknown_labels_body(labels: int) -> dict[str, Any]:
    nodes: list[dict[str, Any]] = [
        {"id": "b", "layer": "building", "label": "building"},
        {"id": "r", "layer": "room", "label": "office"},
    ]
    edges = [{"source": "b", "target": "r"}]
    for i in range(labels):
        nodes.append({"id": f"o{i}", "layer": "object", "label": f"glorp {i} quux"})
        edges.append({"source": "r", "target": f"o{i}"})
    return {"graph": {"nodes": nodes, "edges": edges}}


def test_after_a_504_the_label_work_stops_and_the_slot_is_free(
    graph: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    batches: list[float] = []
    real = StaticEmbedding.embed

    def slow_embed(self: StaticEmbedding, texts: Any) -> Any:
        if len(texts) == LOOKUP_BATCH:  # the request's batches, not the start-up index
            batches.append(time.monotonic())
            time.sleep(SLOW_BATCH_S)
        return real(self, texts)

    monkeypatch.setattr(StaticEmbedding, "embed", slow_embed)
    settings = make_settings(
        request_timeout_s=1.0,
        max_concurrency=1,
        max_queue=0,
        max_nodes=20_000,
        max_body_bytes=4_000_000,
        open_vocab_max_labels=LOOKUP_BATCH * BATCHES,
    )
    with TestClient(create_app(settings)) as client:
        slow = client.post("/affordance", json=_unknown_labels_body(LOOKUP_BATCH * BATCHES))
        assert slow.status_code == 504, slow.text
        done = len(batches)  # the 504 is sent once the work has stopped
        nxt = client.post("/affordance", json={"graph": graph})
        assert nxt.status_code == 200, nxt.text  # the slot is free: not a 503
        assert len(batches) == done  # nothing more ran after the answer
    assert done < BATCHES  # stopped part-way, not run to the end
