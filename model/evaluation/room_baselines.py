"""Room-level reference estimators: P(room holds an object of a's category that affords a),
fitted on training graphs only (truth from the full graphs, `model.evaluation.truth`)."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence

import numpy as np
from scipy.special import expit

from model.data.encoding import EncodedGraph
from model.evaluation.object_baselines import column_categories, fit_logistic
from model.evaluation.truth import (
    has_candidate,
    observed,
    room_known,
    room_rows,
    room_truth,
    rows_by_id,
)
from model.taxonomy.taxonomy import Taxonomy

# Deletion fractions of the partial training copies `RoomContextRooms` is fitted on.
FIT_FRACTIONS = (0.0, 0.2, 0.5)


def _on_rooms(enc: EncodedGraph, taxonomy: Taxonomy, values: np.ndarray) -> np.ndarray:
    """float64 [N, A]: `values` [R, A] on the room rows, 0 elsewhere."""
    out = np.zeros((enc.num_nodes, taxonomy.num_outputs))
    out[room_rows(enc, taxonomy)] = values
    return out


class BaseRate:
    """A constant room success probability per (category, affordance)."""

    def __init__(self, taxonomy: Taxonomy, rate: np.ndarray):
        self.taxonomy = taxonomy
        self.rate = rate  # float64 [A]

    @classmethod
    def fit(cls, full: Sequence[EncodedGraph], taxonomy: Taxonomy) -> BaseRate:
        hits, counts = np.zeros(taxonomy.num_outputs), np.zeros(taxonomy.num_outputs)
        for g in full:
            rows = room_rows(g, taxonomy)
            known = known_outputs(g, taxonomy)[rows]  # [R_g, A]
            hits += np.where(known, room_truth(g)[rows], 0.0).sum(axis=0)
            counts += known.sum(axis=0)
        return cls(taxonomy, np.divide(hits, counts, out=np.zeros_like(hits), where=counts > 0))

    def room_graph(self, enc: EncodedGraph) -> np.ndarray:
        rooms = room_rows(enc, self.taxonomy)
        return _on_rooms(enc, self.taxonomy, np.tile(self.rate, (rooms.size, 1)))


def known_outputs(full: EncodedGraph, taxonomy: Taxonomy) -> np.ndarray:
    """bool [N, A]: `room_known` per output column."""
    return room_known(full, taxonomy)[:, column_categories(taxonomy)]


def candidate_mask(enc: EncodedGraph, taxonomy: Taxonomy) -> np.ndarray:
    """bool [R, A]: per room row, whether an object of the column's category is in the room."""
    has = has_candidate(enc, taxonomy)  # [N, C]
    return has[room_rows(enc, taxonomy)][:, column_categories(taxonomy)]


def partial_training_rooms(
    full: Sequence[EncodedGraph], taxonomy: Taxonomy, fractions: Sequence[float], seed: int
) -> list[tuple[EncodedGraph, np.ndarray]]:
    """Each full graph observed at each fraction: (copy, truth [R, A] of the copy's room rows)."""
    out = []
    for g in full:
        truth = room_truth(g)  # [N, A]
        # unknown truth (`room_known`) as NaN: the fits count known entries only
        truth = np.where(known_outputs(g, taxonomy), truth, np.nan)
        for k, f in enumerate(fractions):
            part = observed(g, taxonomy, f, seed, k)
            out.append((part, truth[rows_by_id(g, part)[room_rows(part, taxonomy)]]))
    return out


class ObservedBaseRate:
    """A constant per (category, affordance) and whether a candidate of it was observed."""

    def __init__(self, taxonomy: Taxonomy, rate: np.ndarray):
        self.taxonomy = taxonomy
        self.rate = rate  # float64 [2, A]: row 0 no candidate observed, row 1 one observed

    @classmethod
    def fit(
        cls,
        full: Sequence[EncodedGraph],
        taxonomy: Taxonomy,
        fractions: Sequence[float] = FIT_FRACTIONS,
        seed: int = 0,
    ) -> ObservedBaseRate:
        hits = np.zeros((2, taxonomy.num_outputs))
        counts = np.zeros((2, taxonomy.num_outputs))
        for part, truth in partial_training_rooms(full, taxonomy, fractions, seed):
            has = candidate_mask(part, taxonomy)  # [R, A]
            for flag in (0, 1):
                sel = (has == bool(flag)) & ~np.isnan(truth)
                hits[flag] += np.where(sel, truth, 0.0).sum(axis=0)
                counts[flag] += sel.sum(axis=0)
        rate = np.divide(hits, counts, out=np.zeros_like(hits), where=counts > 0)
        return cls(taxonomy, rate)

    def room_graph(self, enc: EncodedGraph) -> np.ndarray:
        has = candidate_mask(enc, self.taxonomy)  # [R, A]
        values = np.where(has, self.rate[1][None, :], self.rate[0][None, :])
        return _on_rooms(enc, self.taxonomy, values)


class RoomTypeRate:
    """The base rate per room type (HM3D region vote), shrunk toward the overall base rate."""

    def __init__(self, base: BaseRate, rates: dict[str, np.ndarray]):
        self.base = base
        self.rates = rates  # room type → float64 [A]

    @classmethod
    def fit(
        cls, full: Sequence[EncodedGraph], taxonomy: Taxonomy, prior_rooms: float = 2.0
    ) -> RoomTypeRate:
        base = BaseRate.fit(full, taxonomy)
        hits: dict[str, np.ndarray] = defaultdict(lambda: np.zeros(taxonomy.num_outputs))
        counts: dict[str, np.ndarray] = defaultdict(lambda: np.zeros(taxonomy.num_outputs))
        for g in full:
            rows = room_rows(g, taxonomy)
            truth, known = room_truth(g), known_outputs(g, taxonomy)
            for r in rows.tolist():
                kind = g.room_type[r] if g.room_type is not None else ""
                if kind:
                    hits[kind] += np.where(known[r], truth[r], 0.0)
                    counts[kind] += known[r]
        rates = {k: (hits[k] + prior_rooms * base.rate) / (counts[k] + prior_rooms) for k in counts}
        return cls(base, rates)

    def room_graph(self, enc: EncodedGraph) -> np.ndarray:
        tax = self.base.taxonomy
        rows = room_rows(enc, tax)
        kinds = [enc.room_type[r] if enc.room_type is not None else "" for r in rows.tolist()]
        values = np.asarray(
            [self.rates.get(k, self.base.rate) for k in kinds], dtype=np.float64
        ).reshape(rows.size, tax.num_outputs)
        return _on_rooms(enc, tax, values)


def room_features(enc: EncodedGraph, taxonomy: Taxonomy) -> np.ndarray:
    """float64 [R, classes + 1]: log(1 + count) of each class among each room's objects, then 1."""
    num_classes = len(taxonomy.classes)
    counts = np.zeros((enc.num_nodes, num_classes))  # [N, classes]: rows = rooms
    obj = np.flatnonzero((enc.room >= 0) & (enc.labels < num_classes))
    np.add.at(counts, (enc.room[obj], enc.labels[obj]), 1.0)
    rows = room_rows(enc, taxonomy)
    return np.hstack([np.log1p(counts[rows]), np.ones((rows.size, 1))])


class RoomContextRooms:
    """Per (category, affordance) logistic regression on the room's observed class counts."""

    def __init__(self, taxonomy: Taxonomy, weight: np.ndarray):
        self.taxonomy = taxonomy
        self.weight = weight  # float64 [classes + 1, A]

    @classmethod
    def fit(
        cls,
        full: Sequence[EncodedGraph],
        taxonomy: Taxonomy,
        fractions: Sequence[float] = FIT_FRACTIONS,
        seed: int = 0,
        l2: float = 1e-3,
    ) -> RoomContextRooms:
        xs, ys = [], []
        for part, truth in partial_training_rooms(full, taxonomy, fractions, seed):
            xs.append(room_features(part, taxonomy))
            ys.append(truth)
        width = len(taxonomy.classes) + 1
        x = np.vstack(xs) if xs else np.zeros((0, width))
        y = np.vstack(ys) if ys else np.zeros((0, taxonomy.num_outputs))
        return cls(taxonomy, fit_logistic(x, y, l2=l2, seed=seed, masked=True))

    def room_graph(self, enc: EncodedGraph) -> np.ndarray:
        z = room_features(enc, self.taxonomy) @ self.weight  # [R, A]
        return _on_rooms(enc, self.taxonomy, expit(z))
