"""Fixtures of the taxonomy tests: the packaged raw mapping."""

from __future__ import annotations

import pytest

from model.taxonomy.raw_mapping import RawMapping, load_raw_mapping
from model.taxonomy.taxonomy import Taxonomy


@pytest.fixture(scope="module")
def mapping(taxonomy: Taxonomy) -> RawMapping:
    """The packaged raw mapping, resolved against the packaged taxonomy."""
    return load_raw_mapping(taxonomy=taxonomy)
