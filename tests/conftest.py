"""Fixtures every test package may use: the packaged taxonomy.

Each level below keeps its own conftest for what only its tests share (`tests/model/data`:
the test module's own raw mapping; `tests/model/taxonomy`: the packaged raw mapping).
"""

from __future__ import annotations

import pytest

from model.taxonomy.taxonomy import Taxonomy, load_taxonomy


@pytest.fixture(scope="session")
def taxonomy() -> Taxonomy:
    """The packaged taxonomy, loaded once (a frozen value: tests must not change it)."""
    return load_taxonomy()
