"""The whole evaluation of a checkpoint on held-out graphs: the baselines fitted on the training
graphs, the proper scores of every estimator with their goals, and Tables I/II of the paper.
`evaluate_all` returns the report that `model.evaluation.report` writes."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from model.data.encoding import EncodedGraph
from model.evaluation.object_baselines import ClassPrior, RoomContext, RoomTypeReference
from model.evaluation.paper_tables import (
    PAPER_TABLE_I,
    PAPER_TABLE_II,
    READINGS,
    ArgmaxOneHot,
    ConstantFirst,
    DistributionEstimator,
    PredictorEstimator,
    evaluate_estimator,
    targets,
)
from model.evaluation.proper_scores import proper_scores
from model.evaluation.revealed import (
    KnowingEstimator,
    NeighbourRate,
    revealed_goals,
    revealed_scores,
)
from model.evaluation.room_baselines import (
    BaseRate,
    ObservedBaseRate,
    RoomContextRooms,
    RoomTypeRate,
)
from model.evaluation.success_estimators import (
    DistributionSuccess,
    IndependenceRooms,
    WithoutRoomTypes,
    checkpoint_estimator,
    has_room_types,
)
from model.evaluation.truth import full_graphs
from model.taxonomy.taxonomy import Taxonomy

ESTIMATOR_NAMES = {
    "ceci": "CECI (evaluated checkpoint)",
    "previous": "previous shipped model (v1)",
    "class_prior": "class prior",
    "room_context": "room context (softmax regression)",
    "room_type": "room-type reference",
}
OBJECT_NAMES = {
    "ceci": "CECI (evaluated checkpoint)",
    "ceci_no_room_types": "CECI, room types withheld",
    "previous": "previous shipped model (v1)",
    "class_prior": "class prior",
    "room_context": "room context (logistic regression)",
    "room_type": "room-type reference",
}
ROOM_NAMES = {
    "ceci": "CECI room-level expectation",
    "ceci_no_room_types": "CECI room-level expectation, room types withheld",
    "ceci_independence": "CECI success, independence product",
    "previous": "previous model (v1), independence product",
    "class_prior": "class prior, independence product",
    "room_context": "room context (logistic regression)",
    "room_type": "room-type base rate",
    "base_rate": "constant base rate",
    "observed_base_rate": "base rate given an observed candidate",
}
_UNTYPED = ("ceci_no_room_types",)  # rows only when the test graphs carry room types
GAMING_NAMES = {
    "constant_first": "constant [1, 0, 0] for every node",
    "ceci_argmax": "CECI argmax as a one-hot vector",
    "previous_argmax": "previous model argmax as a one-hot vector",
}


LAST_NAME = "last shipped model (version {})"
REVEALED_NAMES = {
    "ceci": "CECI (evaluated checkpoint), reading the revealed objects",
    "last": "last shipped model (reads no other object's truth)",
    "class_prior": "class prior",
    "neighbour_rate": "revealed same-category rate, room → building → class prior",
}


def knowing(predictor: Any) -> KnowingEstimator:
    """A checkpoint's success estimate knowing revealed outcomes (ignored by a network that does
    not read them)."""
    return lambda g, outcomes: predictor.forward_all(g, rooms=False, outcomes=outcomes).success


def _names(names: dict[str, str], typed: bool, last: dict[str, str]) -> dict[str, str]:
    """Row names in table order: the untyped rows only with room types, `last` after them."""
    out = {k: v for k, v in names.items() if (typed or k not in _UNTYPED) and k != "previous"}
    keys = list(out)
    at = max((keys.index(k) + 1 for k in (*_UNTYPED, "ceci_independence") if k in out), default=1)
    ordered = {k: out[k] for k in keys[:at]} | last | {"previous": names["previous"]}
    return ordered | {k: out[k] for k in keys[at:]}


def _checkpoint(info: Any) -> dict[str, str]:
    return {"name": info.name, "version": info.version, "sha256": info.sha256}


def evaluate_all(
    predictor: Any,
    train_graphs: Sequence[EncodedGraph],
    test_graphs: Sequence[EncodedGraph],
    taxonomy: Taxonomy,
    previous: Any | None = None,
    *,
    last: Any | None = None,
    draws: int = 1000,
    seed: int = 0,
) -> dict[str, Any]:
    """Fit the baselines on `train_graphs`; score them, `predictor`, `previous` and `last` on
    `test_graphs`: proper scores with bootstrap intervals, and Tables I/II."""
    prev = previous if previous is not None else predictor
    class_prior = ClassPrior.fit(train_graphs, taxonomy)
    room_context = RoomContext.fit(train_graphs, taxonomy)
    room_type = RoomTypeReference.fit(train_graphs, taxonomy)
    distributions: dict[str, DistributionEstimator] = {
        "ceci": PredictorEstimator(predictor),
        "previous": PredictorEstimator(prev),
        "class_prior": class_prior,
        "room_context": room_context,
        "room_type": room_type,
    }
    results = {k: evaluate_estimator(e, test_graphs, taxonomy) for k, e in distributions.items()}
    gaming_estimators: dict[str, DistributionEstimator] = {
        "constant_first": ConstantFirst(taxonomy),
        "ceci_argmax": ArgmaxOneHot(distributions["ceci"], taxonomy),
        "previous_argmax": ArgmaxOneHot(distributions["previous"], taxonomy),
    }
    gaming = {}
    for k, e in gaming_estimators.items():
        r = evaluate_estimator(e, test_graphs, taxonomy)
        gaming[k] = {
            "table_i": r["table_i"],
            "per_category": r["per_category"],
            "wasserstein_indexed_category_mean": r["wasserstein_indexed_category_mean"],
        }

    model = checkpoint_estimator(predictor)
    previous_model = DistributionSuccess(prev)
    full_train = full_graphs(train_graphs)
    # Both settings when the test graphs give the model room types as input.
    typed = has_room_types(test_graphs)
    untyped = {"ceci_no_room_types": WithoutRoomTypes(model)} if typed else {}
    last_rows = {"last": checkpoint_estimator(last)} if last is not None else {}
    proper = proper_scores(
        {
            "ceci": model,
            **untyped,
            **last_rows,
            "previous": previous_model,
            "class_prior": class_prior,
            "room_context": room_context,
            "room_type": room_type,
        },
        {
            "ceci": model,
            **untyped,
            "ceci_independence": IndependenceRooms(model),
            **last_rows,
            "previous": previous_model,
            "class_prior": IndependenceRooms(class_prior),
            "room_context": RoomContextRooms.fit(full_train, taxonomy, seed=seed),
            "room_type": RoomTypeRate.fit(full_train, taxonomy),
            "base_rate": BaseRate.fit(full_train, taxonomy),
            "observed_base_rate": ObservedBaseRate.fit(full_train, taxonomy, seed=seed),
        },
        test_graphs,
        taxonomy,
        draws=draws,
        seed=seed,
    )
    knowers: dict[str, KnowingEstimator] = {"ceci": knowing(predictor)}
    if last is not None:
        knowers["last"] = knowing(last)
    knowers["class_prior"] = lambda g, _: class_prior.success_graph(g)
    knowers["neighbour_rate"] = NeighbourRate(class_prior)
    revealed = revealed_scores(knowers, test_graphs, taxonomy, draws=draws, seed=seed)
    last_name = {"last": LAST_NAME.format(last.info.version)} if last is not None else {}
    return {
        "checkpoint": _checkpoint(predictor.info),
        "previous_checkpoint": _checkpoint(prev.info),
        "last_checkpoint": _checkpoint(last.info) if last is not None else None,
        "estimator": type(model).__name__,
        "room_types_input": typed,
        "test_graphs": len(test_graphs),
        "estimator_names": dict(ESTIMATOR_NAMES),
        "object_names": _names(OBJECT_NAMES, typed, last_name),
        "room_names": _names(ROOM_NAMES, typed, last_name),
        "gaming_names": dict(GAMING_NAMES),
        "proper_scores": proper,
        "goals": proper_goals(proper) | revealed_goals(revealed),
        "revealed": revealed,
        "revealed_names": dict(REVEALED_NAMES),
        "readings": dict(READINGS),
        "results": results,
        "gaming": gaming,
        "targets": targets(results),
        "paper": {
            "note": "published figures; a different dataset build",
            "table_i": PAPER_TABLE_I,
            "table_ii_frobenius": PAPER_TABLE_II,
        },
    }


def proper_goals(proper: Mapping[str, Any]) -> dict[str, Any]:
    """The goals on the proper scores, each with the figures it was judged on."""
    obj = proper["objects"]["scores"]
    cats = [c for c in obj["ceci"] if c != "mean"]
    goals: dict[str, Any] = {
        "object_brier": {
            "rule": "mean object Brier <= 0.85 x the previous model's",
            "ceci": obj["ceci"]["mean"]["brier"],
            "reference": obj["previous"]["mean"]["brier"],
            "met": obj["ceci"]["mean"]["brier"] <= 0.85 * obj["previous"]["mean"]["brier"],
        },
        "object_vs_room_type": {
            "rule": "object Brier no worse than the room-type reference in any category",
            "ceci": {c: obj["ceci"][c]["brier"] for c in cats},
            "reference": {c: obj["room_type"][c]["brier"] for c in cats},
            "met": all(obj["ceci"][c]["brier"] <= obj["room_type"][c]["brier"] for c in cats),
        },
    }
    room_brier, room_base = {}, {}
    for level, entry in proper["rooms"].items():
        sc = entry["all"]["scores"]
        room_brier[level] = {
            "ceci": sc["ceci"]["mean"]["brier"],
            "reference": sc["previous"]["mean"]["brier"],
            "met": sc["ceci"]["mean"]["brier"] <= 0.8 * sc["previous"]["mean"]["brier"],
        }
        room_base[level] = {
            "ceci": {c: sc["ceci"][c]["brier"] for c in cats},
            "reference": {c: sc["base_rate"][c]["brier"] for c in cats},
            "met": all(sc["ceci"][c]["brier"] < sc["base_rate"][c]["brier"] for c in cats),
        }
    goals["room_brier"] = {
        "rule": "mean room Brier <= 0.8 x the independence product of the previous model, "
        "at every deletion level",
        "levels": room_brier,
        "met": all(v["met"] for v in room_brier.values()),
    }
    goals["room_vs_constant"] = {
        "rule": "room Brier below the constant base rate in every category, at every level",
        "levels": room_base,
        "met": all(v["met"] for v in room_base.values()),
    }
    return goals
