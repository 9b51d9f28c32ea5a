"""GET /healthz, /readyz and /taxonomy."""

from __future__ import annotations

from fastapi.testclient import TestClient

from model.taxonomy.taxonomy import load_taxonomy
from service.api.app import create_app
from tests.service.support import make_settings


def test_healthz_is_ok(client: TestClient) -> None:
    resp = client.get("/healthz")
    assert resp.status_code == 200
    assert resp.json() == {"status": "ok"}


def test_readyz_reports_the_loaded_model(client: TestClient) -> None:
    resp = client.get("/readyz")
    assert resp.status_code == 200
    info = client.app.state.predictor.info  # type: ignore[attr-defined]
    body = resp.json()
    unavailable = client.app.state.open_vocabulary_error  # type: ignore[attr-defined]
    assert body.pop("open_vocabulary") == {"available": unavailable is None, "reason": unavailable}
    assert body == {
        "status": "ready",
        "model": {"name": info.name, "version": info.version, "sha256": info.sha256},
    }


def test_readyz_is_503_before_the_model_is_loaded() -> None:
    # Without `with`, the lifespan does not run, so no model is loaded.
    client = TestClient(create_app(make_settings()))
    resp = client.get("/readyz")
    assert resp.status_code == 503
    assert resp.json()["detail"][0]["type"] == "not_ready"
    assert client.get("/healthz").status_code == 200


def test_taxonomy_lists_classes_categories_and_phrases(client: TestClient) -> None:
    body = client.get("/taxonomy").json()
    tax = load_taxonomy()
    assert body["classes"] == list(tax.classes)
    assert len(body["classes"]) == 45
    assert set(body["categories"]) == set(tax.categories)
    for name, cat in tax.categories.items():
        assert body["categories"][name]["affordances"] == list(cat.affordances)
        assert body["categories"][name]["phrases"] == {
            a: list(cat.phrases[a]) for a in cat.affordances
        }
    assert "drag" in body["categories"]["chair"]["phrases"]["dragged"]
