"""Fixtures for the service tests: the example graph, settings and a client with the lifespan run.

The tests use the real predictor with the shipped checkpoint and the real planner.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from tests.service.support import EXAMPLE_GRAPH, make_settings


@pytest.fixture(scope="session")
def example_graph_data() -> dict[str, Any]:
    with open(EXAMPLE_GRAPH, encoding="utf-8") as f:
        data: dict[str, Any] = json.load(f)
    return data


@pytest.fixture
def graph(example_graph_data: dict[str, Any]) -> dict[str, Any]:
    """A fresh deep copy of the example graph, safe to edit."""
    return copy.deepcopy(example_graph_data)


@pytest.fixture(scope="session")
def client() -> Iterator[TestClient]:
    """One app with default test settings, lifespan started (model loaded)."""
    with TestClient(create_app(make_settings())) as c:
        yield c
