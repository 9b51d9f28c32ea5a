"""One header policy for every HTML response (the viewer's CSP with `frame-ancestors 'none'`,
nosniff, a referrer policy), the static copy of the page included; examples are served only
from regular files inside their folder."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from tests.service.support import make_settings


@pytest.fixture(scope="module")
def client() -> TestClient:
    return TestClient(create_app(make_settings(viewer=True)))


@pytest.mark.parametrize(
    "path", ["/viewer", "/viewer/static/index.html", "/docs", "/redoc", "/docs/oauth2-redirect"]
)
def test_every_html_page_gets_the_policy(client: TestClient, path: str) -> None:
    resp = client.get(path)
    assert resp.status_code == 200, path
    assert resp.headers["content-type"].startswith("text/html")
    csp = resp.headers["content-security-policy"]
    for directive in ("frame-ancestors 'none'", "object-src 'none'", "base-uri 'none'"):
        assert directive in csp, (path, csp)
    assert resp.headers["x-content-type-options"] == "nosniff"
    assert resp.headers["referrer-policy"] == "no-referrer"


def test_the_viewer_pages_allow_only_their_own_origin(client: TestClient) -> None:
    page = client.get("/viewer").headers["content-security-policy"]
    static = client.get("/viewer/static/index.html").headers["content-security-policy"]
    assert page == static
    assert page.startswith("default-src 'self';") and "http" not in page


def test_other_responses_are_not_sniffed(client: TestClient) -> None:
    for path in ("/healthz", "/viewer/static/viewer.js", "/nope"):
        resp = client.get(path)
        assert resp.headers["x-content-type-options"] == "nosniff", path
        assert "content-security-policy" not in resp.headers, path


def test_examples_are_regular_files_inside_the_folder(tmp_path: Path) -> None:
    folder = tmp_path / "examples"
    folder.mkdir()
    graph = {"nodes": [], "edges": []}
    (folder / "kept.json").write_text(json.dumps(graph), "utf-8")
    secret = tmp_path / "secret.json"
    secret.write_text(json.dumps({**graph, "secret": True}), "utf-8")
    (folder / "outside.json").symlink_to(secret)  # a link out of the folder
    (folder / "inside.json").symlink_to(folder / "kept.json")  # a link within it
    os.mkfifo(folder / "fifo.json")  # would block a reader
    (folder / "dir.json").mkdir()
    client = TestClient(create_app(make_settings(viewer=True, viewer_examples_dir=folder)))
    names = [e["name"] for e in client.get("/viewer/examples").json()["examples"]]
    assert names == ["inside", "kept"]
    for name in ("outside", "fifo", "dir"):
        assert client.get(f"/viewer/examples/{name}").status_code == 404, name
    assert client.get("/viewer/examples/inside").json() == graph
