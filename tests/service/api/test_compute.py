"""Where the work runs: on the event loop only for a small body (CECI_INLINE_MAX_BYTES) whose
work is fixed (our format, no explanation, no label new to the open vocabulary); else in a
worker thread, at most CECI_WORK_THREADS at once, with BLAS capped."""

from __future__ import annotations

import importlib.util
import json
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import pytest
from fastapi.testclient import TestClient
from threadpoolctl import threadpool_info

from model.graph.scene_graph import SceneGraph
from model.nn.predictor import Prediction, Predictor
from service.api.app import create_app
from tests.service.support import REPO_ROOT, make_settings


class ThreadRecorder:
    """The real predictor, remembering the name of the thread each `predict` ran on."""

    def __init__(self, inner: Predictor):
        self.inner, self.taxonomy, self.info = inner, inner.taxonomy, inner.info
        self.mapping, self.labels = inner.mapping, inner.labels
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


def _ran_on(predictor: Predictor, path: str, body: dict[str, Any], **settings: Any) -> bool:
    """Whether `body`'s prediction ran on the event loop's thread."""
    recorder = ThreadRecorder(predictor)
    with TestClient(create_app(make_settings(**settings))) as client:
        client.app.state.predictor = recorder  # type: ignore[attr-defined]
        loop_thread = client.portal.call(lambda: threading.current_thread().name)  # type: ignore[union-attr]
        resp = client.post(path, json=body)
    assert resp.status_code == 200, resp.text
    (ran_on,) = recorder.threads
    return bool(ran_on == loop_thread)


def _with_labels(graph: dict[str, Any], words: list[str]) -> dict[str, Any]:
    """`graph` with its first objects relabelled by `words`."""
    out = json.loads(json.dumps(graph))
    objects = [n for n in out["nodes"] if n["layer"] == "object"]
    for node, word in zip(objects, words, strict=False):
        node["label"], node["raw_label"] = word, word
    return out


def test_a_small_body_of_new_unknown_labels_goes_to_a_worker(
    predictor: Predictor, graph: dict[str, Any]
) -> None:
    words = [f"zorbquax{i}flim" for i in range(5)]  # nobody's label: open-vocabulary lookups
    body = {"graph": _with_labels(graph, words)}
    assert not _ran_on(predictor, "/affordance", body, inline_max_bytes=1 << 20)
    # looked up now: the same labels again cost dictionary lookups only, on the loop
    assert _ran_on(predictor, "/affordance", body, inline_max_bytes=1 << 20)
    # without label evidence no lookup is made
    fresh = {"graph": _with_labels(graph, ["qwizzlebop"]), "use_labels": False}
    assert _ran_on(predictor, "/affordance", fresh, inline_max_bytes=1 << 20)


def test_explanations_and_other_formats_go_to_a_worker(
    predictor: Predictor, graph: dict[str, Any]
) -> None:
    explained = {"graph": graph, "explain": True}
    assert not _ran_on(predictor, "/affordance", explained, inline_max_bytes=1 << 20)
    hydra = json.loads((REPO_ROOT / "service/api/examples/hydra_office_floor.json").read_text())
    if importlib.util.find_spec("spark_dsg") is None:
        pytest.skip("spark_dsg is not installed")
    assert not _ran_on(predictor, "/affordance", {"graph": hydra}, inline_max_bytes=1 << 20)


def test_blas_threads_are_capped_once_the_model_is_loaded() -> None:
    with TestClient(create_app(make_settings(blas_threads=1))):
        blas = [p for p in threadpool_info() if p["user_api"] == "blas"]
        assert blas and all(p["num_threads"] == 1 for p in blas)


def test_worker_threads_are_bounded(predictor: Predictor, graph: dict[str, Any]) -> None:
    """With one work thread, concurrent requests never compute at the same time."""
    active, peak = 0, 0
    lock = threading.Lock()

    class Counting(ThreadRecorder):
        def predict(self, graph: SceneGraph, **options: Any) -> Prediction:
            nonlocal active, peak
            with lock:
                active += 1
                peak = max(peak, active)
            try:
                time.sleep(0.05)
                return self.inner.predict(graph, **options)
            finally:
                with lock:
                    active -= 1

    settings = make_settings(inline_max_bytes=0, work_threads=1)
    with TestClient(create_app(settings)) as client:
        client.app.state.predictor = Counting(predictor)  # type: ignore[attr-defined]
        with ThreadPoolExecutor(4) as pool:
            statuses = list(
                pool.map(
                    lambda _: client.post("/affordance", json={"graph": graph}).status_code,
                    range(4),
                )
            )
    assert statuses == [200] * 4
    assert peak == 1
