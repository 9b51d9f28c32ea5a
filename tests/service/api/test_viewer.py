"""GET /viewer and its endpoints, without a browser: when it is on, what is public and what needs
the token, the examples, the graph reader, and that the page loads nothing from elsewhere.
(tests/service/api/test_viewer_browser.py drives the page in Chromium.)"""

from __future__ import annotations

import json
import re
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.api.config import is_loopback
from service.api.routes.viewer import STATIC_DIR
from tests.service.support import REPO_ROOT, make_settings

STATIC_FILES = ("viewer.js", "viewer.css", "favicon.svg")


@pytest.mark.parametrize(
    ("host", "setting", "served"),
    [
        ("127.0.0.1", None, True),
        ("localhost", None, True),
        ("::1", None, True),
        ("0.0.0.0", None, False),
        ("192.0.2.7", None, False),
        ("0.0.0.0", True, True),
        ("127.0.0.1", False, False),
    ],
)
def test_viewer_is_on_by_default_on_loopback_only(
    host: str, setting: bool | None, served: bool
) -> None:
    settings = make_settings(host=host, viewer=setting)
    assert settings.viewer_enabled is served
    client = TestClient(create_app(settings))  # no lifespan: the page needs no model
    assert client.get("/viewer").status_code == (200 if served else 404)
    assert client.get("/viewer/static/viewer.js").status_code == (200 if served else 404)


def test_is_loopback() -> None:
    assert is_loopback("127.0.0.2") and is_loopback("[::1]") and is_loopback("LOCALHOST")
    assert not is_loopback("0.0.0.0") and not is_loopback("robot.local") and not is_loopback("")


def test_page_and_static_files_are_served_with_a_strict_policy(client: TestClient) -> None:
    page = client.get("/viewer")
    assert page.headers["content-type"].startswith("text/html")
    assert "default-src 'self'" in page.headers["content-security-policy"]
    for name in STATIC_FILES:
        resp = client.get(f"/viewer/static/{name}")
        assert resp.status_code == 200, name
    assert client.get("/viewer/static/../app.py").status_code == 404


def test_nothing_is_loaded_from_another_origin() -> None:
    """No CDN: every src/href of the page is local, and the code fetches only its own API."""
    page = (STATIC_DIR / "index.html").read_text(encoding="utf-8")
    refs = re.findall(r'(?:src|href)="([^"]+)"', page)
    assert refs and all(r.startswith(("/viewer/static/", "#")) for r in refs), refs
    for name in ("viewer.js", "viewer.css"):
        text = (STATIC_DIR / name).read_text(encoding="utf-8")
        urls = set(re.findall(r"https?://[^\s\"'`)]+", text))
        assert urls <= {"http://www.w3.org/2000/svg"}, (name, urls)
        assert "@import" not in text and "eval(" not in text


def test_static_files_are_package_data() -> None:
    pyproject = (REPO_ROOT / "pyproject.toml").read_text(encoding="utf-8")
    line = next(ln for ln in pyproject.splitlines() if ln.startswith('"service.api"'))
    for path in STATIC_DIR.iterdir():
        assert f'"static/*{path.suffix}"' in line, path.name


def test_examples_are_listed_and_served_as_stored(client: TestClient) -> None:
    listing = client.get("/viewer/examples").json()["examples"]
    by_name = {e["name"]: e for e in listing}
    assert by_name["office_floor"]["format"] == "scene_graph"
    assert by_name["hydra_office_floor"]["format"] == "spark_dsg"
    stored = json.loads((REPO_ROOT / "examples" / "office_floor.json").read_text("utf-8"))
    assert by_name["office_floor"]["nodes"] == len(stored["nodes"])
    assert client.get("/viewer/examples/office_floor").json() == stored
    missing = client.get("/viewer/examples/nope")
    assert missing.status_code == 404
    assert "GET /viewer/examples" in missing.json()["detail"][0]["msg"]
    assert client.get("/viewer/examples/..%2Fpyproject").status_code == 404


def test_examples_folder_is_a_setting(tmp_path: Any) -> None:
    (tmp_path / "tiny.json").write_text(json.dumps({"nodes": [], "edges": []}), "utf-8")
    (tmp_path / "broken.json").write_text("{not json", "utf-8")
    client = TestClient(create_app(make_settings(viewer_examples_dir=tmp_path)))
    assert client.get("/viewer/examples").json() == {
        "examples": [{"name": "tiny", "format": "scene_graph", "nodes": 0}]
    }
    gone = TestClient(create_app(make_settings(viewer_examples_dir=tmp_path / "absent")))
    assert gone.get("/viewer/examples").json() == {"examples": []}


def test_graph_reader_returns_our_shape(client: TestClient, graph: dict[str, Any]) -> None:
    ours = client.post("/viewer/graph", json={"graph": graph}).json()
    assert [n["id"] for n in ours["graph"]["nodes"]] == [n["id"] for n in graph["nodes"]]
    dsg = client.get("/viewer/examples/hydra_office_floor").json()
    read = client.post("/viewer/graph", json={"graph": dsg}).json()
    layers = {n["layer"] for n in read["graph"]["nodes"]}
    assert {"room", "object"} <= layers
    # The ids are those the API answers with.
    plan_ids = {n["id"] for n in client.post("/affordance", json={"graph": dsg}).json()["nodes"]}
    assert plan_ids <= {n["id"] for n in read["graph"]["nodes"]}


def test_graph_reader_errors_are_the_apis(client: TestClient, graph: dict[str, Any]) -> None:
    graph["edges"].append({"source": "corridor", "target": "nowhere", "relation": "contains"})
    resp = client.post("/viewer/graph", json={"graph": graph})
    assert resp.status_code == 422
    assert any("nowhere" in item["msg"] for item in resp.json()["detail"])


def test_with_a_token_the_page_is_public_and_the_data_is_not(graph: dict[str, Any]) -> None:
    with TestClient(create_app(make_settings(api_token="s3cret"))) as client:
        assert client.get("/viewer").status_code == 200
        assert client.get("/viewer/static/viewer.js").status_code == 200
        for method, path, body in [
            ("GET", "/viewer/examples", None),
            ("GET", "/viewer/examples/office_floor", None),
            ("POST", "/viewer/graph", {"graph": graph}),
        ]:
            assert client.request(method, path, json=body).status_code == 401, path
            ok = client.request(method, path, json=body, headers={"authorization": "Bearer s3cret"})
            assert ok.status_code == 200, path
        # A prefix is not a way around the token.
        assert client.get("/viewer/staticx").status_code == 401
