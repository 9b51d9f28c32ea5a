"""Object-level baselines: room-mate counts, the class prior and the context regressions."""

from __future__ import annotations

import numpy as np

from model.evaluation.object_baselines import (
    ClassPrior,
    RoomContext,
    RoomTypeReference,
    room_class_counts,
)
from model.evaluation.paper_tables import evaluate_estimator
from tests.model import tiny_scenes as fx


def test_room_class_counts_count_room_mates() -> None:
    tax = fx.taxonomy()
    enc = fx.encode(fx.scene(["office"], 0), tax, fx.raw_mapping(tax), "s")
    counts = room_class_counts(enc, len(tax.classes))
    chair_rows = np.flatnonzero(enc.category == 0)
    desk = tax.classes.index("desk")
    assert counts[chair_rows, desk].tolist() == [1.0] * len(chair_rows)
    assert counts[0].sum() == 0  # the building row lies in no room


def test_class_prior_is_the_training_mean_per_class() -> None:
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    train = fx.graphs(10, 1, tax, mapping)
    prior = ClassPrior.fit(train, tax)
    chair = tax.classes.index("chair")
    rows = []
    for g in train:
        assert g.target is not None and g.has_target is not None
        rows += [g.target[i] for i in np.flatnonzero(g.has_target & (g.labels == chair))]
    assert np.allclose(prior.means[chair], np.mean(rows, axis=0))


def test_context_baselines_beat_the_class_prior_on_context_data() -> None:
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    train, test = fx.graphs(20, 1, tax, mapping), fx.graphs(6, 3, tax, mapping)
    w = {
        name: evaluate_estimator(est.fit(train, tax), test, tax)[
            "wasserstein_indexed_category_mean"
        ]
        for name, est in (("prior", ClassPrior), ("room", RoomContext), ("type", RoomTypeReference))
    }
    assert w["room"] < 0.5 * w["prior"]
    assert w["type"] < 0.5 * w["prior"]
