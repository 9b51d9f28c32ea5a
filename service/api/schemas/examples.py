"""The OpenAPI examples: the example graphs, package data of `service.api` (`examples/*.json`)."""

from __future__ import annotations

import json
from collections.abc import Callable
from importlib.resources import files
from typing import Any

EXAMPLE_GRAPH = "office_floor"  # our JSON: an office floor (the README's example)
EXAMPLE_SPARK_DSG = "hydra_office_floor"  # the same floor as `DynamicSceneGraph.save` writes it
SPARK_DSG_TITLE = "SparkDsgGraph"  # the title of the `graph` field's Spark-DSG alternative


def example(name: str) -> dict[str, Any]:
    """The example graph `name` (`service/api/examples/<name>.json`), freshly parsed."""
    text = files("service.api").joinpath("examples", f"{name}.json").read_text(encoding="utf-8")
    data: dict[str, Any] = json.loads(text)
    return data


def with_graph_examples(*bodies: dict[str, Any]) -> Callable[[dict[str, Any]], None]:
    """A `json_schema_extra` hook that adds `bodies`, each with the example graph, as examples,
    and the Spark-DSG example document to the `graph` field's Spark-DSG alternative."""

    def extra(schema: dict[str, Any]) -> None:
        graph = example(EXAMPLE_GRAPH)
        schema["examples"] = [{"graph": graph, **body} for body in bodies]
        for alternative in schema.get("properties", {}).get("graph", {}).get("anyOf", []):
            if alternative.get("title") == SPARK_DSG_TITLE:
                alternative["examples"] = [example(EXAMPLE_SPARK_DSG)]

    return extra
