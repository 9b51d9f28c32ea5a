"""Hydra label spaces over HTTP: the apartment graph (older Spark-DSG encoding, unnamed semantic
labels) is understood with its label space given in the request or by CECI_LABELSPACE; without
one it still answers, with one warning; bad label spaces are 422s or a start-up exit 2; an
unavailable open vocabulary is said at start-up and in /readyz, and the service keeps serving."""

from __future__ import annotations

import json
import logging
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from model.taxonomy import open_vocab
from model.taxonomy.label_space import load_label_space
from service.api.app import create_app
from service.cli.main import main
from tests.model.interop import apartment
from tests.service.support import make_settings

try:
    import spark_dsg as sd
except ImportError:
    sd = None

requires_dsg = pytest.mark.skipif(sd is None, reason="spark_dsg (ceci-planner[hydra]) missing")

CHAIRS = {"O(0)", "O(1)", "O(2)"}
TABLES, LAMPS = {"O(3)", "O(4)"}, {"O(5)", "O(6)"}
TASK = "a chair to drag"


def apartment_graph() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(apartment.GRAPH_FILE.read_text(encoding="utf-8"))
    return data


def inline_label_space() -> dict[str, str]:
    return {str(k): v for k, v in load_label_space(apartment.LABEL_SPACE_FILE).names.items()}


def plan_body(**extra: Any) -> dict[str, Any]:
    return {"graph": apartment_graph(), "task": TASK, "start": {"node": "R(0)"}, **extra}


@pytest.fixture(scope="module")
def configured_client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    """An app with CECI_LABELSPACE set to a folder holding the apartment's label space."""
    folder = tmp_path_factory.mktemp("label_spaces")
    shutil.copy(apartment.LABEL_SPACE_FILE, folder / "apartment_label_space.yaml")
    shutil.copy(apartment.LABEL_SPACE_FILE, folder / "other.yaml")
    with TestClient(create_app(make_settings(labelspace=folder))) as c:
        yield c


@pytest.fixture(scope="module")
def file_client() -> Iterator[TestClient]:
    """An app with CECI_LABELSPACE set to the apartment's label-space file (the default)."""
    with TestClient(create_app(make_settings(labelspace=apartment.LABEL_SPACE_FILE))) as c:
        yield c


def assert_apartment_understood(client: TestClient, **extra: Any) -> None:
    affordance = client.post("/affordance", json={"graph": apartment_graph(), **extra})
    assert affordance.status_code == 200, affordance.text
    labels = {n["id"]: n["label"] for n in affordance.json()["nodes"]}
    assert {i for i, label in labels.items() if label == "chair"} == CHAIRS
    plan = client.post("/plan", json=plan_body(**extra))
    assert plan.status_code == 200, plan.text
    body = plan.json()
    assert body["targets"] and body["targets"][0]["id"] in CHAIRS
    assert {t["id"] for t in body["targets"]} <= CHAIRS
    assert not any("semantic_label" in w for w in body["warnings"])


@requires_dsg
def test_request_field_inline_label_space(client: TestClient) -> None:
    assert_apartment_understood(client, labelspace=inline_label_space())


@requires_dsg
def test_configured_file_applies_without_a_request_field(file_client: TestClient) -> None:
    assert_apartment_understood(file_client)


@requires_dsg
def test_configured_folder_is_picked_by_name(configured_client: TestClient) -> None:
    assert_apartment_understood(configured_client, labelspace="apartment")
    assert_apartment_understood(configured_client, labelspace="apartment_label_space")


@requires_dsg
def test_request_label_space_comes_before_the_configured_one(file_client: TestClient) -> None:
    swapped = {str(apartment.CHAIR): "table", str(apartment.TABLE): "chair"}
    response = file_client.post(
        "/affordance", json={"graph": apartment_graph(), "labelspace": swapped}
    )
    assert response.status_code == 200, response.text
    labels = {n["id"]: n["label"] for n in response.json()["nodes"]}
    assert {i for i, label in labels.items() if label == "chair"} == TABLES


@requires_dsg
def test_without_a_label_space_it_answers_with_one_warning(client: TestClient) -> None:
    response = client.post("/plan", json=plan_body())
    assert response.status_code == 200, response.text
    body = response.json()
    about = [w for w in body["warnings"] if "semantic_label" in w]
    assert len(about) == 1
    assert "CECI_LABELSPACE" in about[0] and "`labelspace`" in about[0]
    assert not ({t["id"] for t in body["targets"]} & CHAIRS)  # unknown objects: not chairs
    labels = client.post("/affordance", json={"graph": apartment_graph()}).json()["nodes"]
    assert all(n["label"] == "unknown" for n in labels)


@pytest.mark.parametrize(
    ("labelspace", "fragment"),
    [
        ({"seven": "chair"}, "labelspace['seven']: label id 'seven' is not an integer"),
        ({"7": ""}, "labelspace['7']: name of label 7 is empty"),
        ({"7": 3}, "labelspace['7']: name of label 7 must be text"),
        ({"-7": "chair"}, "labelspace['-7']"),
        ([["7", "chair"]], "an object {semantic label id: name}"),
        (7, "an object {semantic label id: name}"),
        ("", "1 to 100 characters"),
    ],
)
def test_bad_inline_label_space_is_a_422_naming_the_key(
    client: TestClient, labelspace: Any, fragment: str
) -> None:
    for path, body in (("/plan", plan_body()), ("/affordance", {"graph": apartment_graph()})):
        response = client.post(path, json={**body, "labelspace": labelspace})
        assert response.status_code == 422, response.text
        items = response.json()["detail"]
        assert any(i["loc"] == ["body", "labelspace"] and fragment in i["msg"] for i in items)


@requires_dsg
def test_unknown_label_space_name_is_a_422(
    client: TestClient, configured_client: TestClient
) -> None:
    for c, fragment in (
        (client, "no label spaces are"),
        (configured_client, "known: apartment, other"),
    ):
        response = c.post("/plan", json=plan_body(labelspace="mpcat40"))
        assert response.status_code == 422, response.text
        (item,) = response.json()["detail"]
        assert item["loc"] == ["body", "labelspace"] and fragment in item["msg"]


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("- {label: 1, name: chair}\n", "expected a mapping"),
        ("label_names:\n  - {label: 1, name: a}\n  - {label: 1, name: b}\n", "line 3"),
        ("label_names:\n  - {label: x, name: a}\n", "line 2"),
        ("label_names:\n  - {label: 1, name: ''}\n", "is empty"),
    ],
)
def test_bad_configured_file_stops_serve_with_exit_2(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    text: str,
    fragment: str,
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(text, encoding="utf-8")
    monkeypatch.setenv("CECI_LABELSPACE", str(bad))
    assert main(["serve", "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert "labelspace" in err and str(bad) in err and fragment in err


def test_missing_configured_file_stops_serve_with_exit_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("CECI_LABELSPACE", str(tmp_path / "missing.yaml"))
    assert main(["serve", "--port", "0"]) == 2
    assert "no such file or folder" in capsys.readouterr().err


def test_open_vocabulary_unavailable_is_said_at_startup_and_in_readyz(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture, graph: dict[str, Any]
) -> None:
    reason = "open-vocabulary labels need the 'wordllama' package, which is not installed"

    def unavailable(*args: Any, **kwargs: Any) -> Any:
        raise open_vocab.OpenVocabUnavailable(reason)

    monkeypatch.setattr(open_vocab.OpenVocabulary, "load", classmethod(unavailable))
    with (
        caplog.at_level(logging.WARNING, logger="ceci.labels"),
        TestClient(create_app(make_settings())) as c,
    ):
        ready = c.get("/readyz")
        assert ready.status_code == 200
        assert ready.json()["open_vocabulary"] == {"available": False, "reason": reason}
        plan = c.post("/plan", json={"graph": graph, "task": TASK, "start": {"node": "corridor"}})
        assert plan.status_code == 200, plan.text
    said = [r.getMessage() for r in caplog.records if r.name == "ceci.labels"]
    assert len(said) == 1 and "open vocabulary unavailable" in said[0] and reason in said[0]


def test_readyz_says_the_open_vocabulary_is_available(client: TestClient) -> None:
    if open_vocab.importlib.util.find_spec(open_vocab.EMBEDDING_PACKAGE) is None:
        pytest.skip("wordllama is not installed here")
    assert client.get("/readyz").json()["open_vocabulary"] == {"available": True, "reason": None}
