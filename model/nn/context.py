"""CECI v2: a message-passing network over the building → room → object hierarchy, three heads.

Rooms and buildings read log(1 + count) of their objects' classes; states come back down to the
objects. Heads, all [*, A]: `distribution` (per-category softmax logits), `success` (one sigmoid
per affordance) and `room`, a hazard model P = 1 - exp(-(w_a · H_observed + H_unseen)) with
H_observed the sum of softplus(z_ia) over the room's objects and H_unseen = softplus(W_q h_room).
Success and room logits pass through per-output calibration `scale * z + shift`. With
`config.evidence`, the known outcomes of other objects (`model.nn.evidence`) enter each object's
state, its success logit and its room's unseen hazard, and a known outcome is certain in its
room's observed hazard.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from model.data.encoding import EncodedGraph
from model.nn.categories import category_mask
from model.nn.config import ContextConfig
from model.nn.evidence import FEATURES_PER_OUTPUT, KnownOutcomes, evidence_features
from model.taxonomy.room_types import MAX_TYPES_PER_ROOM
from model.taxonomy.taxonomy import UNKNOWN_LABEL, Taxonomy

# Dropout sites, in forward order; each mask is [rows of that site, hidden].
DROPOUT_SITES = ("building", "room1", "room2", "object1", "object2")


class ContextInputError(ValueError):
    """The encoded graph cannot be read by the v2 network; the message says why."""


@dataclass(frozen=True, slots=True)
class LabelLayout:
    """Where the input labels are: classes first, then the structural labels and `unknown`."""

    num_classes: int
    room: int
    building: int
    unknown: int

    @classmethod
    def of(cls, taxonomy: Taxonomy) -> LabelLayout:
        index = taxonomy.label_index()
        return cls(len(taxonomy.classes), index["room"], index["building"], index[UNKNOWN_LABEL])


@dataclass(slots=True)
class ContextInputs:
    """One graph (or a batch of graphs) as the v2 network reads it."""

    bldg_rows: np.ndarray  # int64 [B]
    room_rows: np.ndarray  # int64 [R]
    obj_rows: np.ndarray  # int64 [M]: the objects whose outputs are computed
    bldg_x: np.ndarray  # float32 [B, F]: log1p counts per counted class, log1p(rooms)
    room_x: np.ndarray  # float32 [R, F]: log1p counts per counted class, log1p(objects)
    room_type: np.ndarray  # int64 [R]: room-type index, -1 none
    # int64 [R, K]: a composite room's further types, -1 pad (K = MAX_TYPES_PER_ROOM - 1); read
    # only where room_type >= 0. Without config.composite_room_types, all -1 and a composite
    # room's room_type is -1
    room_type_extra: np.ndarray
    room_bld: np.ndarray  # int64 [R]: building position, -1 none
    obj_label: np.ndarray  # int64 [M]: class index
    obj_room: np.ndarray  # int64 [M]: room position, -1 none
    obj_bld: np.ndarray  # int64 [M]: building position, -1 none
    obj_cat: np.ndarray  # int64 [M]: category index
    # What is known of some objects (`model.nn.evidence`); all zero/False when nothing is
    obj_known: np.ndarray | None = None  # bool [M, A]: outcomes known (own slice)
    obj_afforded: np.ndarray | None = None  # bool [M, A]: known and afforded
    obj_evidence: np.ndarray | None = None  # float32 [M, 6A]: others' outcomes, leave-one-out
    room_evidence: np.ndarray | None = None  # float32 [R, 6A]: the room's and building's

    def with_outcomes(
        self, outcomes: KnownOutcomes, category_sizes: Sequence[int]
    ) -> ContextInputs:
        """A copy that knows `outcomes` (bool [M, A] each, rows of obj_rows)."""
        own = _slice_mask(tuple(category_sizes))[self.obj_cat]  # [M, A]
        obj_ev, room_ev = evidence_features(
            outcomes,
            self.obj_room,
            self.obj_bld,
            len(self.room_rows),
            len(self.bldg_rows),
            self.room_bld,
            own,
        )
        out = copy.copy(self)
        out.obj_known, out.obj_afforded = outcomes.known & own, outcomes.afforded & own
        out.obj_evidence, out.room_evidence = obj_ev, room_ev
        return out


def _parents(enc: EncodedGraph) -> np.ndarray:
    """int64 [N]: the row of each row's `contains` parent, -1 for none."""
    n = enc.num_nodes
    edges = np.asarray(enc.edge_index, dtype=np.int64).reshape(2, -1)  # [2, E]
    if edges.size and (int(edges.min()) < 0 or int(edges.max()) >= n):
        raise ContextInputError(f"edge_index names a row outside [0, {n})")
    parent = np.full(n, -1, dtype=np.int64)
    parent[edges[1]] = edges[0]
    return parent


def _counts(row: np.ndarray, col: np.ndarray, rows: int, width: int) -> np.ndarray:
    """float32 [rows, width]: how often each (row, col) pair occurs."""
    flat = np.bincount(row * width + col, minlength=rows * width)  # [rows * width]
    return flat.reshape(rows, width).astype(np.float32)


def context_inputs(
    enc: EncodedGraph,
    layout: LabelLayout,
    config: ContextConfig,
    objects: str = "category",
) -> ContextInputs:
    """The v2 network's inputs for an encoded graph."""
    n = enc.num_nodes
    labels = np.asarray(enc.labels, dtype=np.int64)  # [N]
    if n and (int(labels.min()) < 0 or int(labels.max()) >= config.num_labels):
        raise ContextInputError(f"labels must lie within [0, {config.num_labels})")
    parent = _parents(enc)  # [N]
    is_bldg = labels == layout.building  # [N]
    is_room = labels == layout.room  # [N]
    is_class = labels < layout.num_classes  # [N]: objects with a class
    counted = is_class | ((labels == layout.unknown) & (config.unknown == "input"))  # [N]
    column = np.where(is_class, labels, layout.num_classes)  # [N]: unknown → the extra column

    bldg_rows = np.flatnonzero(is_bldg)
    room_rows = np.flatnonzero(is_room)
    bpos = np.full(n, -1, dtype=np.int64)  # [N]: row → building position
    bpos[bldg_rows] = np.arange(bldg_rows.size)
    rpos = np.full(n, -1, dtype=np.int64)  # [N]: row → room position
    rpos[room_rows] = np.arange(room_rows.size)
    # A room's building is its parent; an object's is its room's, else its parent.
    room_bld = np.where(parent[room_rows] >= 0, bpos[np.maximum(parent[room_rows], 0)], -1)
    room_of = np.asarray(enc.room, dtype=np.int64)  # [N]: room row of objects, -1 none
    obj_room_pos = np.where(room_of >= 0, rpos[np.maximum(room_of, 0)], -1)  # [N]
    par_bld = np.where(parent >= 0, bpos[np.maximum(parent, 0)], -1)  # [N]
    bld_via_room = np.where(
        obj_room_pos >= 0, room_bld[np.maximum(obj_room_pos, 0)] if room_rows.size else -1, -1
    )  # [N]
    obj_bld_all = np.where(obj_room_pos >= 0, bld_via_room, par_bld)  # [N]

    width = config.count_columns
    in_room = np.flatnonzero(counted & (obj_room_pos >= 0))
    room_counts = _counts(obj_room_pos[in_room], column[in_room], room_rows.size, width)
    in_bldg = np.flatnonzero(counted & (obj_bld_all >= 0))
    bldg_counts = _counts(obj_bld_all[in_bldg], column[in_bldg], bldg_rows.size, width)
    rooms_per_bldg = np.bincount(room_bld[room_bld >= 0], minlength=bldg_rows.size)  # [B]
    room_x = np.hstack([np.log1p(room_counts), np.log1p(room_counts.sum(1, keepdims=True))])
    bldg_x = np.hstack([np.log1p(bldg_counts), np.log1p(rooms_per_bldg[:, None])])

    category = np.asarray(enc.category, dtype=np.int64)  # [N]
    want = category >= 0
    if objects == "labelled":
        if enc.has_target is None:
            raise ContextInputError("objects='labelled' needs a graph encoded with targets")
        want &= enc.has_target
    elif objects != "category":
        raise ContextInputError(f"objects must be 'category' or 'labelled', got {objects!r}")
    obj_rows = np.flatnonzero(want & is_class)
    room_label = (
        np.full(n, -1, dtype=np.int64)
        if enc.room_label is None
        else np.asarray(enc.room_label, dtype=np.int64)
    )
    room_type = room_label[room_rows]
    room_type = np.where(room_type < config.num_room_types, room_type, -1)
    extra = np.full((room_rows.size, MAX_TYPES_PER_ROOM - 1), -1, dtype=np.int64)  # [R, K]
    if enc.room_label_extra is not None:
        given = np.asarray(enc.room_label_extra, dtype=np.int64)[room_rows]  # [R, K]
        if config.composite_room_types:
            extra = np.where((given >= 0) & (given < config.num_room_types), given, -1)
        else:  # as a network trained without composites reads them: no type
            room_type = np.where((given >= 0).any(axis=1), -1, room_type)
    return ContextInputs(
        bldg_rows=bldg_rows,
        room_rows=room_rows,
        obj_rows=obj_rows,
        bldg_x=bldg_x.astype(np.float32),
        room_x=room_x.astype(np.float32),
        room_type=room_type,
        room_type_extra=extra,
        room_bld=room_bld,
        obj_label=labels[obj_rows],
        obj_room=obj_room_pos[obj_rows],
        obj_bld=obj_bld_all[obj_rows],
        obj_cat=category[obj_rows],
    )


def room_type_mix(x: ContextInputs) -> tuple[np.ndarray, np.ndarray]:
    """Each room's types and their weights: int64 [R, K + 1] (-1 pad) and float32 [R, K + 1],
    1/k on each of a room's k types (one for a plain type), 0 on padding and on untyped rooms."""
    types = np.concatenate([x.room_type[:, None], x.room_type_extra], axis=1)  # [R, K + 1]
    valid = (types >= 0) & (x.room_type >= 0)[:, None]  # [R, K + 1]
    count = np.maximum(valid.sum(axis=1, keepdims=True), 1)  # [R, 1]
    return np.where(valid, types, -1), (valid / count).astype(np.float32)


def object_room_mix(
    x: ContextInputs, types: np.ndarray, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """`room_type_mix` (types, weights [R, K + 1]) of each output object's room: int64
    [M, K + 1], float32 [M, K + 1] (no types, weight 0, for objects without a room)."""
    m, width = len(x.obj_rows), types.shape[1]
    if types.shape[0] == 0:
        return np.full((m, width), -1, dtype=np.int64), np.zeros((m, width), dtype=np.float32)
    pos = np.maximum(x.obj_room, 0)
    has = (x.obj_room >= 0)[:, None]  # [M, 1]
    return np.where(has, types[pos], -1), np.where(has, weights[pos], 0.0).astype(np.float32)


def _shift(index: np.ndarray, offset: int) -> np.ndarray:
    return np.where(index >= 0, index + offset, -1)


def collate(items: Sequence[ContextInputs]) -> ContextInputs:
    """Several graphs' inputs as one (positions shifted; `*_rows` stay per graph)."""
    b_off = np.cumsum([0] + [len(x.bldg_rows) for x in items])
    r_off = np.cumsum([0] + [len(x.room_rows) for x in items])

    def cat(name: str, shift: np.ndarray | None = None) -> np.ndarray:
        parts = [getattr(x, name) for x in items]
        if shift is not None:
            parts = [_shift(p, int(o)) for p, o in zip(parts, shift, strict=False)]
        return np.concatenate(parts) if parts else np.zeros(0, np.int64)

    return ContextInputs(
        bldg_rows=cat("bldg_rows"),
        room_rows=cat("room_rows"),
        obj_rows=cat("obj_rows"),
        bldg_x=np.concatenate([x.bldg_x for x in items]),
        room_x=np.concatenate([x.room_x for x in items]),
        room_type=cat("room_type"),
        room_type_extra=np.concatenate([x.room_type_extra for x in items])
        if items
        else np.zeros((0, MAX_TYPES_PER_ROOM - 1), np.int64),
        room_bld=cat("room_bld", b_off),
        obj_label=cat("obj_label"),
        obj_room=cat("obj_room", r_off),
        obj_bld=cat("obj_bld", b_off),
        obj_cat=cat("obj_cat"),
        **_collate_outcomes(items),
    )


_OUTCOME_FIELDS = ("obj_known", "obj_afforded", "obj_evidence", "room_evidence")


def _collate_outcomes(items: Sequence[ContextInputs]) -> dict[str, np.ndarray | None]:
    """The outcome fields of `collate`: None where no item has any, else zeros fill the gaps."""
    given = [x for x in items if x.obj_known is not None]
    if not given:
        return dict.fromkeys(_OUTCOME_FIELDS)
    a = given[0].obj_known.shape[1]  # type: ignore[union-attr]
    width = {"obj_known": a, "obj_afforded": a, "obj_evidence": FEATURES_PER_OUTPUT * a}
    width["room_evidence"] = FEATURES_PER_OUTPUT * a
    out: dict[str, np.ndarray | None] = {}
    for name in _OUTCOME_FIELDS:
        rows = "room_rows" if name == "room_evidence" else "obj_rows"
        dtype = np.float32 if name.endswith("evidence") else bool
        parts = [
            v
            if (v := getattr(x, name)) is not None
            else np.zeros((len(getattr(x, rows)), width[name]), dtype)
            for x in items
        ]
        out[name] = np.concatenate(parts)
    return out


@dataclass(slots=True)
class ContextOutputs:
    """Logits of the three heads (success and room ones calibrated)."""

    distribution: Tensor  # [M, A]
    success: Tensor  # [M, A]
    room: Tensor  # [R, A]


def _pad(h: Tensor) -> Tensor:
    """h [K, H] with a zero row appended: [K + 1, H] (row K stands for "none")."""
    return torch.cat([h, h.new_zeros(1, h.shape[1])])


def _rows(index: np.ndarray, none: int) -> Tensor:
    """int64 [M] positions with -1 (none) replaced by `none`, the padding row of a table."""
    return torch.from_numpy(np.where(index >= 0, index, none))


# Below this many output objects, finding the distinct ones costs more than it saves.
DISTINCT_MIN_OBJECTS = 256


def distinct_objects(x: ContextInputs) -> tuple[np.ndarray, np.ndarray]:
    """Objects with the same (class, room, building, own known outcomes) have the same inputs,
    hence outputs (others' outcomes are the room's and building's less their own): int64 [U]
    the first object of each distinct key, and int64 [M] each object's key."""
    nr, nb = len(x.room_rows), len(x.bldg_rows)
    key = (x.obj_label * (nr + 1) + (x.obj_room + 1)) * (nb + 1) + (x.obj_bld + 1)  # [M]
    if x.obj_known is not None and x.obj_afforded is not None and x.obj_known.any():
        bits = np.concatenate([x.obj_known, x.obj_afforded], axis=1)  # [M, 2A]
        code = bits.astype(np.int64) @ (np.int64(1) << np.arange(bits.shape[1], dtype=np.int64))
        key = np.stack([key, code], axis=1)  # [M, 2]
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        return first, inverse.reshape(-1)
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


class ContextNet(nn.Module):
    """The v2 network. `forward` takes `ContextInputs` and optional dropout masks (`DROPOUT_SITES`
    → [rows, hidden], scaled by 1/(1 - p)); without masks, no dropout."""

    success_scale: Tensor  # buffers [A]: the calibration maps (identity until fitted)
    success_shift: Tensor
    room_scale: Tensor
    room_shift: Tensor

    def __init__(self, config: ContextConfig):
        super().__init__()
        self.config = config
        h, a = config.hidden, config.num_outputs
        f = config.count_columns + 1
        self.building = nn.Linear(f, h)
        self.room_counts = nn.Linear(f, h)
        self.room_types = nn.Embedding(max(config.num_room_types, 1), h)
        self.room_from_building = nn.Linear(h, h, bias=False)
        self.room_hidden = nn.Linear(h, h)
        self.room_head = nn.Linear(h, a)
        self.object_class = nn.Embedding(config.num_classes, h)
        self.object_from_room = nn.Linear(h, h)
        self.object_from_building = nn.Linear(h, h, bias=False)
        self.object_hidden = nn.Linear(h, h)
        self.distribution_head = nn.Linear(h, a)
        self.success_head = nn.Linear(h, a)
        if config.class_type_term:
            # one success logit per (class, room type, output), added where the room has a type
            self.class_type = nn.Embedding(config.num_classes * max(config.num_room_types, 1), a)
            nn.init.zeros_(self.class_type.weight)
        if config.evidence:  # others' known outcomes: into the object, its success, its room
            width = FEATURES_PER_OUTPUT * a
            self.object_evidence = nn.Linear(width, h, bias=False)
            self.success_evidence = nn.Linear(width, a, bias=False)
            self.room_evidence = nn.Linear(width, a, bias=False)
            for layer in (self.success_evidence, self.room_evidence):
                nn.init.zeros_(layer.weight)
        # softplus(0.5413) = 1: observed objects start as independent (the product rule)
        self.room_observed = nn.Parameter(torch.full((a,), OBSERVED_INIT))
        for name in ("success", "room"):
            self.register_buffer(f"{name}_scale", torch.ones(a))
            self.register_buffer(f"{name}_shift", torch.zeros(a))
        self._slices = category_mask(config.category_sizes)  # bool [C, A]; not saved

    def forward(self, x: ContextInputs, masks: dict[str, Tensor] | None = None) -> ContextOutputs:
        def drop(h: Tensor, site: str) -> Tensor:
            return h * masks[site].to(h.dtype) if masks is not None else h

        t = torch.from_numpy
        dtype = self.building.weight.dtype  # float64 in training, float32 when served
        nb, nr = len(x.bldg_rows), len(x.room_rows)
        hb = drop(F.relu(self.building(t(x.bldg_x).to(dtype))), "building")  # [B, H]
        hb_pad = _pad(hb)  # [B + 1, H]
        types, weights = room_type_mix(x)  # [R, K + 1] each
        type_emb = self.room_types(t(np.maximum(types, 0)))  # [R, K + 1, H]
        r = self.room_counts(t(x.room_x).to(dtype))  # [R, H]
        r = r + (type_emb * t(weights).to(dtype)[..., None]).sum(1)  # the mean type embedding
        r = r + self.room_from_building(hb_pad).index_select(0, _rows(x.room_bld, nb))
        hr = drop(F.relu(r), "room1")  # [R, H]
        hr = drop(F.relu(self.room_hidden(hr)), "room2")  # [R, H]
        # Without dropout masks, each distinct (class, room, building) runs once (U <= M rows).
        first: np.ndarray | slice = slice(None)
        expand = None
        if masks is None and len(x.obj_rows) >= DISTINCT_MIN_OBJECTS:
            first, expand = distinct_objects(x)
        label = x.obj_label[first]  # [U]
        o = self.object_class(t(label))  # [U, H]
        room_term = self.object_from_room(_pad(hr))  # [R + 1, H]: per room; row R, none: bias
        o = o + room_term.index_select(0, _rows(x.obj_room[first], nr))
        o = o + self.object_from_building(hb_pad).index_select(0, _rows(x.obj_bld[first], nb))
        evidence = self.config.evidence  # the layers run even on no evidence (as DDP needs)
        if evidence:
            width = self.object_evidence.in_features
            obj_ev = (
                t(x.obj_evidence[first]).to(dtype)
                if x.obj_evidence is not None
                else o.new_zeros(len(label), width)
            )  # [U, 6A]
            o = o + self.object_evidence(obj_ev)
        ho = drop(F.relu(o), "object1")  # [U, H]
        ho = drop(F.relu(self.object_hidden(ho)), "object2")  # [U, H]
        distribution, raw_success = self.distribution_head(ho), self.success_head(ho)  # [U, A]
        if evidence:
            raw_success = raw_success + self.success_evidence(obj_ev)
        if self.config.class_type_term:
            obj_types, obj_weights = object_room_mix(x, types, weights)  # [M, K + 1] each
            num_types = max(self.config.num_room_types, 1)
            cell = label[:, None] * num_types + np.maximum(obj_types[first], 0)  # [U, K + 1]
            w = t(obj_weights[first]).to(dtype)[..., None]  # [U, K + 1, 1]; 0 on no type
            raw_success = raw_success + (self.class_type(t(cell)).to(dtype) * w).sum(1)
        if expand is not None:
            index = t(expand)
            distribution, raw_success = distribution[index], raw_success[index]  # [M, A]
        success = raw_success * self.success_scale + self.success_shift  # [M, A]
        # Observed hazard per room: sum over its objects of softplus(raw logit), own slice only.
        own = self._slices.index_select(0, t(x.obj_cat)) & t(x.obj_room >= 0)[:, None]  # [M, A]
        contrib = F.softplus(raw_success.detach())  # [M, A]
        if evidence and x.obj_known is not None and x.obj_afforded is not None:
            # a known outcome is certain: a hazard of KNOWN_HAZARD for yes, 0 for no
            known = t(x.obj_known)  # [M, A]
            sure = t(x.obj_afforded).to(contrib.dtype) * KNOWN_HAZARD  # [M, A]
            contrib = torch.where(known, sure, contrib)
        contrib = contrib * own
        observed = hr.new_zeros(nr + 1, contrib.shape[1])  # [R + 1, A]; row R: the roomless
        observed = observed.index_add(0, _rows(x.obj_room, nr), contrib)[:nr]  # [R, A]
        unseen = self.room_head(hr)  # [R, A]
        if evidence:
            room_ev = (
                t(x.room_evidence).to(dtype)
                if x.room_evidence is not None
                else hr.new_zeros(nr, self.room_evidence.in_features)
            )  # [R, 6A]
            unseen = unseen + self.room_evidence(room_ev)
        hazard = F.softplus(self.room_observed) * observed + F.softplus(unseen)
        room = hazard_logit(hazard) * self.room_scale + self.room_shift  # [R, A]
        return ContextOutputs(distribution, success, room)


OBSERVED_INIT = 0.5413248546129181  # softplus^-1(1)
KNOWN_HAZARD = 30.0  # a known afforder's hazard: its room holds one with P = 1 - e^-30
HAZARD_MIN = 1e-6  # hazards below this are read as this (P ~ 1e-6), keeping the logit finite


def hazard_logit(hazard: Tensor) -> Tensor:
    """logit(1 - exp(-h)) = h + log(1 - exp(-h)), stably, for h >= 0 (clamped at HAZARD_MIN)."""
    h = hazard.clamp(min=HAZARD_MIN)
    return h + torch.log(-torch.expm1(-h))


@functools.lru_cache(maxsize=8)
def _slice_mask(category_sizes: tuple[int, ...]) -> np.ndarray:
    """bool [C, A]: `category_mask` as a numpy array (read-only, shared)."""
    mask = category_mask(category_sizes).numpy()
    mask.flags.writeable = False
    return mask
