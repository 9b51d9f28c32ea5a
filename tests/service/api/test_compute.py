"""Small bodies are computed on the event loop, large ones in a worker thread (CECI_INLINE_MAX_BYTES)."""

from __future__ import annotations

import json
import threading
from typing import Any

import pytest
from fastapi.testclient import TestClient

from model.graph.scene_graph import SceneGraph
from model.nn.predictor import Prediction, Predictor
from service.api.app import create_app
from tests.service.support import make_settings


class ThreadRecorder:
    """The real predictor, remembering the name of the thread each `predict` ran on."""

    def __init__(self, inner: Predictor):
        self.inner, self.taxonomy, self.info = inner, inner.taxonomy, inner.info
        self.mapping = inner.mapping
        self.threads: list[str] = []

    def predict(self, graph: SceneGraph, **options: Any) -> Prediction:
        self.threads.append(threading.current_thread().name)
        return self.inner.predict(graph, **options)


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    return Predictor.from_checkpoint(make_settings().model_path)


@pytest.mark.parametrize(("inline_max_bytes", "inline"), [(1 << 20, True), (0, False)])
@pytest.mark.parametrize("path", ["/affordance", "/plan"])
def test_work_runs_inline_only_for_small_bodies(
    predictor: Predictor,
    graph: dict[str, Any],
    inline_max_bytes: int,
    inline: bool,
    path: str,
) -> None:
    body: dict[str, Any] = {"graph": graph}
    if path == "/plan":
        body |= {"task": "fetch a chair to drag", "start": {"node": "corridor"}}
    assert len(json.dumps(body)) < 1 << 20
    recorder = ThreadRecorder(predictor)
    with TestClient(create_app(make_settings(inline_max_bytes=inline_max_bytes))) as client:
        client.app.state.predictor = recorder  # type: ignore[attr-defined]
        loop_thread = client.portal.call(lambda: threading.current_thread().name)  # type: ignore[union-attr]
        resp = client.post(path, json=body)
    assert resp.status_code == 200, resp.text
    (ran_on,) = recorder.threads
    assert (ran_on == loop_thread) is inline
