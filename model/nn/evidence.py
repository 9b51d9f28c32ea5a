"""What is known of some objects (named sub-categories, inspections) as the v2 network's input.

Each object may carry known outcomes: `known` bool [M, A] (within its category's slice) and
`afforded` bool [M, A]. An object reads the known outcomes of the *other* objects of its category
in its room and in its building (its own never reaches its own input), and each room reads those
of its room and building:

    per output a and scope s ∈ {room, building}: log1p(k), log1p(p), (p + 1/2) / (k + 1) - 1/2

with k the objects whose outcome for a is known and p those of them that afford a.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FEATURES_PER_OUTPUT = 6  # (room, building) × (log1p k, log1p p, centred rate)


@dataclass(slots=True)
class KnownOutcomes:
    """Known outcomes of the output objects: bool [M, A] each (`afforded` only where `known`)."""

    known: np.ndarray
    afforded: np.ndarray

    @classmethod
    def none(cls, m: int, a: int) -> KnownOutcomes:
        z = np.zeros((m, a), dtype=bool)
        return cls(z, z.copy())


def _features(k: np.ndarray, p: np.ndarray) -> np.ndarray:
    """float32 [..., 3A] from known counts k and positive counts p, [..., A] each."""
    rate = (p + 0.5) / (k + 1.0) - 0.5
    return np.concatenate([np.log1p(k), np.log1p(p), rate], axis=-1).astype(np.float32)


def evidence_features(
    outcomes: KnownOutcomes,
    obj_room: np.ndarray,
    obj_bld: np.ndarray,
    num_rooms: int,
    num_buildings: int,
    room_bld: np.ndarray,
    own_slice: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """float32 [M, 6A] per object (leave-one-out, own category slice only) and float32 [R, 6A]
    per room, from outcomes [M, A], obj_room/obj_bld int64 [M] (-1 none), room_bld int64 [R] and
    own_slice bool [M, A] (the object's category slice)."""
    known = (outcomes.known & own_slice).astype(np.float64)  # [M, A]
    pos = known * outcomes.afforded  # [M, A]
    a = known.shape[1]

    def totals(index: np.ndarray, rows: int, values: np.ndarray) -> np.ndarray:
        """[rows + 1, A]: values [M, A] summed per index (-1, none: into the last row)."""
        flat = (np.where(index >= 0, index, rows)[:, None] * a + np.arange(a)).ravel()  # [M A]
        return np.bincount(flat, weights=values.ravel(), minlength=(rows + 1) * a).reshape(-1, a)

    room_k, room_p = totals(obj_room, num_rooms, known), totals(obj_room, num_rooms, pos)
    bld_k = totals(obj_bld, num_buildings, known)
    bld_p = totals(obj_bld, num_buildings, pos)
    r = np.where(obj_room >= 0, obj_room, num_rooms)  # [M]
    b = np.where(obj_bld >= 0, obj_bld, num_buildings)  # [M]
    in_room = (obj_room >= 0)[:, None]  # [M, 1]
    in_bld = (obj_bld >= 0)[:, None]
    # others' outcomes only: the totals less the object's own, within its own slice
    obj = np.concatenate(
        [
            _features(
                (room_k[r] - known) * in_room * own_slice,
                (room_p[r] - pos) * in_room * own_slice,
            ),
            _features(
                (bld_k[b] - known) * in_bld * own_slice,
                (bld_p[b] - pos) * in_bld * own_slice,
            ),
        ],
        axis=1,
    )  # [M, 6A]
    rb = np.where(room_bld >= 0, room_bld, num_buildings)  # [R]
    has_b = (room_bld >= 0)[:, None]  # [R, 1]
    room = np.concatenate(
        [
            _features(room_k[:num_rooms], room_p[:num_rooms]),
            _features(bld_k[rb] * has_b, bld_p[rb] * has_b),
        ],
        axis=1,
    )  # [R, 6A]
    return obj, room


def reveal_truth(
    labelled: np.ndarray,
    truth: np.ndarray,
    slice_mask: np.ndarray,
    fraction: float,
    rng: np.random.Generator,
) -> KnownOutcomes:
    """Each labelled object's outcomes (truth float [M, A] > 0, within slice_mask bool [M, A])
    made known with probability `fraction`; labelled bool [M]."""
    shown = labelled & (rng.random(labelled.shape[0]) < fraction)  # [M]
    known = slice_mask & shown[:, None]  # [M, A]
    return KnownOutcomes(known, known & (truth > 0))
