"""The small raw mapping the converter tests share (a plain builder, not a fixture)."""

from __future__ import annotations

from model.taxonomy.raw_mapping import RawMapping, parse_raw_mapping
from model.taxonomy.taxonomy import load_taxonomy

SMALL_MAPPING_TSV = (
    "raw_name\tclass\taffordances\tnote\noffice chair\tchair\t\t\nwall\tdrop\t\t\nvoid\tdrop\t\t\n"
)


def small_mapping() -> RawMapping:
    """office chair → chair; wall and void dropped; against the packaged taxonomy."""
    return parse_raw_mapping(SMALL_MAPPING_TSV, load_taxonomy())
