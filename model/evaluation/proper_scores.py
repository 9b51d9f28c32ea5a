"""The proper-score evaluation: object- and room-level Brier, log loss and ECE per category, with
reliability data and scene-bootstrap intervals of the differences to a reference estimator."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from model.data.encoding import EncodedGraph
from model.evaluation.scores import (
    SceneSums,
    bootstrap_weights,
    ece_if_calibrated,
    interval,
    reliability,
    scores,
)
from model.evaluation.success_estimators import ObjectSuccess, RoomSuccess
from model.evaluation.truth import (
    has_candidate,
    labelled_rows,
    object_truth,
    observed,
    room_known,
    room_rows,
    room_truth,
    rows_by_id,
)
from model.taxonomy.taxonomy import Taxonomy

METRICS = ("brier", "log_loss", "ece")
FRACTIONS = (0.0, 0.2, 0.5)  # share of nodes' worth of objects deleted, room level


@dataclass(slots=True)
class Records:
    """One estimator's (p, y) rows for one category: p, y float64 [M, k], scene int64 [M], and
    for rooms whether an object of the category was observed there (bool [M])."""

    p: np.ndarray
    y: np.ndarray
    scene: np.ndarray
    observed: np.ndarray


def stack(parts: list[Records], k: int) -> Records:
    """The parts' rows as one set of records (k columns)."""
    if not parts:
        z = np.zeros((0, k))
        return Records(z, z.copy(), np.zeros(0, np.int64), np.zeros(0, bool))
    return Records(
        np.vstack([r.p for r in parts]),
        np.vstack([r.y for r in parts]),
        np.concatenate([r.scene for r in parts]),
        np.concatenate([r.observed for r in parts]),
    )


def object_records(
    est: ObjectSuccess, tests: Sequence[EncodedGraph], taxonomy: Taxonomy
) -> dict[str, Records]:
    """Per category, the estimator's success against the truth on the labelled test nodes."""
    slices = list(taxonomy.output_slices.values())
    parts: dict[int, list[Records]] = {c: [] for c in range(len(slices))}
    for s, g in enumerate(tests):
        p, y = est.success_graph(g), object_truth(g)  # [N, A] each
        rows = labelled_rows(g)
        for c, sl in enumerate(slices):
            r = rows[g.category[rows] == c]
            if r.size:
                ones = np.ones(r.size, bool)
                parts[c].append(Records(p[r, sl], y[r, sl], np.full(r.size, s), ones))
    return {
        name: stack(parts[c], slices[c].stop - slices[c].start)
        for c, name in enumerate(taxonomy.categories)
    }


@dataclass(slots=True)
class Observation:
    """A test scene seen partially: the full graph, the observed copy and its truth per row."""

    scene: int
    part: EncodedGraph
    truth: np.ndarray  # float64 [N_part, A]: the full graph's room truth on the copy's rows
    has_candidate: np.ndarray  # bool [N_part, C]: an object of category c observed in the room
    known: np.ndarray  # bool [N_part, C]: the room truth of category c is known (scored)


def observations(
    tests: Sequence[EncodedGraph], taxonomy: Taxonomy, fraction: float, seed: int
) -> list[Observation]:
    """The test graphs with `fraction` deleted (seeded per scene), and their room truth."""
    out = []
    for s, g in enumerate(tests):
        part = observed(g, taxonomy, fraction, seed)
        rows = rows_by_id(g, part)
        truth, known = room_truth(g)[rows], room_known(g, taxonomy)[rows]
        out.append(Observation(s, part, truth, has_candidate(part, taxonomy), known))
    return out


def room_records(
    est: RoomSuccess, obs: Sequence[Observation], taxonomy: Taxonomy
) -> dict[str, Records]:
    """Per category, the estimator's room success against the full graphs' truth."""
    slices = list(taxonomy.output_slices.values())
    parts: dict[int, list[Records]] = {c: [] for c in range(len(slices))}
    for o in obs:
        p = est.room_graph(o.part)  # [N, A]
        all_rows = room_rows(o.part, taxonomy)
        for c, sl in enumerate(slices):
            rows = all_rows[o.known[all_rows, c]]
            parts[c].append(
                Records(
                    p[rows, sl],
                    o.truth[rows, sl],
                    np.full(rows.size, o.scene),
                    o.has_candidate[rows, c],
                )
            )
    return {
        name: stack(parts[c], slices[c].stop - slices[c].start)
        for c, name in enumerate(taxonomy.categories)
    }


def _defined(records: Mapping[str, Records]) -> list[str]:
    """The categories with at least one item."""
    return [c for c, r in records.items() if r.p.shape[0] > 0]


def score_table(records: Mapping[str, Records]) -> dict[str, Any]:
    """Scores per category and their mean over the categories that have items."""
    out: dict[str, Any] = {c: scores(r.p, r.y).to_dict() for c, r in records.items()}
    cats = _defined(records)
    out["mean"] = {
        m: float(np.mean([out[c][m] for c in cats])) if cats else float("nan") for m in METRICS
    } | {"rows": int(sum(out[c]["rows"] for c in records))}
    return out


def differences(
    ref: Mapping[str, Records],
    other: Mapping[str, Records],
    weights: np.ndarray,
) -> dict[str, Any]:
    """ref − other per category and for the category mean: point value and 95% interval."""
    scenes = weights.shape[1]
    draws: dict[str, dict[str, np.ndarray]] = {}
    point: dict[str, dict[str, float]] = {}
    for c in ref:
        a, b = ref[c], other[c]
        sa = SceneSums.of(a.p, a.y, a.scene, scenes).under(weights)
        sb = SceneSums.of(b.p, b.y, b.scene, scenes).under(weights)
        draws[c] = {m: sa[m] - sb[m] for m in METRICS}
        ea, eb = scores(a.p, a.y), scores(b.p, b.y)
        point[c] = {m: getattr(ea, m) - getattr(eb, m) for m in METRICS}
    cats = _defined(ref)
    nan = np.full(weights.shape[0], np.nan)
    draws["mean"] = {
        m: np.mean([draws[c][m] for c in cats], axis=0) if cats else nan for m in METRICS
    }
    point["mean"] = {
        m: float(np.mean([point[c][m] for c in cats])) if cats else float("nan") for m in METRICS
    }
    out: dict[str, Any] = {}
    for c, per in draws.items():
        out[c] = {}
        for m in METRICS:
            lo, hi = interval(per[m])
            out[c][m] = {"difference": point[c][m], "low": lo, "high": hi}
    return out


def _subset(records: Mapping[str, Records]) -> dict[str, Records]:
    return {
        c: Records(r.p[r.observed], r.y[r.observed], r.scene[r.observed], r.observed[r.observed])
        for c, r in records.items()
    }


def _level(
    records: Mapping[str, Mapping[str, Records]], reference: str, weights: np.ndarray
) -> dict[str, Any]:
    """Scores, reliability data and differences to `reference` for one set of records."""
    return {
        "scores": {e: score_table(r) for e, r in records.items()},
        "reliability": {
            e: {c: reliability(x.p, x.y) for c, x in r.items()} for e, r in records.items()
        },
        "differences": {
            e: differences(records[reference], r, weights)
            for e, r in records.items()
            if e != reference
        },
    }


def proper_scores(
    object_estimators: Mapping[str, ObjectSuccess],
    room_estimators: Mapping[str, RoomSuccess],
    tests: Sequence[EncodedGraph],
    taxonomy: Taxonomy,
    *,
    reference: str = "ceci",
    fractions: Sequence[float] = FRACTIONS,
    draws: int = 1000,
    seed: int = 0,
) -> dict[str, Any]:
    """Object- and room-level scores of every estimator, with bootstrap differences to
    `reference` (which must be in both mappings)."""
    weights = bootstrap_weights(len(tests), draws, seed)  # [draws, scenes]
    objects = {e: object_records(est, tests, taxonomy) for e, est in object_estimators.items()}
    rooms: dict[str, Any] = {}
    for f in fractions:
        obs = observations(tests, taxonomy, f, seed)
        recs = {e: room_records(est, obs, taxonomy) for e, est in room_estimators.items()}
        observed_only = {e: _subset(r) for e, r in recs.items()}
        rooms[f"{f:g}"] = {
            "deleted_fraction": f,
            "all": _level(recs, reference, weights),
            "observed": {"scores": {e: score_table(r) for e, r in observed_only.items()}},
        }
    objects_level = _level(objects, reference, weights)
    objects_level["ece_if_calibrated"] = {
        c: ece_if_calibrated(r.p, seed=seed) for c, r in objects[reference].items()
    }
    return {
        "bootstrap": {"draws": draws, "seed": seed, "scenes": len(tests), "level": 0.95},
        "reference": reference,
        "objects": objects_level,
        "rooms": rooms,
    }
