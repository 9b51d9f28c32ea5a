"""Fixtures of the data tests: each test module's own small raw mapping."""

from __future__ import annotations

import pytest

from model.taxonomy.raw_mapping import RawMapping, parse_raw_mapping
from model.taxonomy.taxonomy import Taxonomy


@pytest.fixture(scope="module")
def mapping(request: pytest.FixtureRequest, taxonomy: Taxonomy) -> RawMapping:
    """The requesting module's `MAPPING_TSV` parsed against the packaged taxonomy."""
    text = getattr(request.module, "MAPPING_TSV", None)
    if not isinstance(text, str):
        pytest.fail(f"{request.module.__name__} uses `mapping` but defines no MAPPING_TSV string")
    return parse_raw_mapping(text, taxonomy)
