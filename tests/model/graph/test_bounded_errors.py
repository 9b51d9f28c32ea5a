"""Errors stay small however bad the input: at most MAX_PROBLEMS problems, the rest counted,
and the work linear in the input."""

from __future__ import annotations

from typing import Any

import pytest

from model.graph.document import explain_counted
from model.graph.errors import MAX_PROBLEMS, Problem, ProblemsError, SceneGraphError
from model.graph.scene_graph import SceneGraph
from model.graph.types import DEFAULT_LIMITS


def base() -> dict[str, Any]:
    return {
        "nodes": [
            {"id": "b", "layer": "building", "label": "building"},
            {"id": "r", "layer": "room", "label": "room"},
        ],
        "edges": [{"source": "b", "target": "r"}],
    }


def test_problems_error_keeps_the_first_and_counts_the_rest() -> None:
    exc = ProblemsError((Problem(("x", i), "bad") for i in range(250)), omitted=7)
    assert len(exc.problems) == MAX_PROBLEMS
    assert exc.problems[0].loc == ("x", 0)
    assert exc.omitted == 150 + 7 and exc.total == 257
    assert "257 problem(s)" in str(exc)


def test_a_million_non_object_edges_give_a_small_exact_error() -> None:
    data = base()
    data["edges"] = [1] * 1_000_000
    problems, omitted = explain_counted(data, DEFAULT_LIMITS)
    assert len(problems) == MAX_PROBLEMS
    assert problems[0].loc == ("edges", 0) and "must be an object" in problems[0].msg
    assert len(problems) + omitted == 1_000_000


def test_many_bad_nodes_are_counted_exactly() -> None:
    data = base()
    data["nodes"] += [{"id": f"n{i}", "layer": "room", "label": ""} for i in range(5_000)]
    with pytest.raises(SceneGraphError) as info:
        SceneGraph.from_dict(data, DEFAULT_LIMITS)
    assert len(info.value.problems) == MAX_PROBLEMS
    assert info.value.total == 5_000


def test_graph_level_problems_are_capped_where_they_are_found() -> None:
    data = base()
    data["edges"] = data["edges"] * 300_001  # 300,000 duplicates of one edge
    with pytest.raises(SceneGraphError) as info:
        SceneGraph.from_dict(data, DEFAULT_LIMITS)
    err = info.value
    assert len(err.problems) == MAX_PROBLEMS
    assert err.problems[0].loc == ("edges", 1) and "duplicate" in err.problems[0].msg
    assert err.total == 300_000


def test_node_and_edge_problems_share_the_cap() -> None:
    data = base()
    data["nodes"] += [{"id": f"n{i}", "layer": "attic", "label": "x"} for i in range(60)]
    data["edges"] += [{"source": "r", "target": f"ghost{i}"} for i in range(80)]
    problems, omitted = explain_counted(data, DEFAULT_LIMITS)
    assert len(problems) == MAX_PROBLEMS
    assert problems[0].loc == ("nodes", "n0", "layer")  # nodes first, in input order
    assert len(problems) + omitted == 140
