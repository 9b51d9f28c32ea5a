"""CECI v2: a message-passing network over the building → room → object hierarchy, three heads.

Messages go up as counts and come back down as hidden states:

- every room sums the one-hot classes of its objects (`ContextInputs.room_x`: log(1 + count) per
  class, then log(1 + total)), every building those of all its objects (`bldg_x`, then
  log(1 + rooms)); objects that resolve to no class are left out (`unknown="drop"`) or counted
  as one more class (`"input"`);
- a building's state is `relu(W_b bldg_x)`; a room's is a two-layer MLP of its counts, its type
  (an embedding added when `room_label` names one; the mean of its types' embeddings for a
  composite label, with `composite_room_types`) and its building's state;
- an object's state is a two-layer MLP of its class embedding, its room's and its building's
  states (zeros when it has none).

Heads, all [*, A] over the concatenated affordances of every category:

- `distribution`: logits of the paper's per-category distribution (softmax within the object's
  own category slice);
- `success`: logits of P(this object affords a), one sigmoid per affordance of its category;
- `room`: logits of P(the room holds at least one object of category c that affords a | graph),
  for every room, objects observed or not. It is a hazard model: the room's observed objects of
  c add their success hazards -log(1 - s_ia) = softplus(z_ia) (raw success logits, no gradient
  back into the object head), discounted by a learned weight per output (same-room objects are
  not independent), and the room's state adds the hazard of objects not observed,
  softplus(W_q h_room): P = 1 - exp(-(w_a · H_observed + H_unseen)).

Success and room logits pass through per-output affine calibration (`scale * z + shift`, buffers:
identity until `model.training.calibration` fits them). HM3D statistics carry no positions, so
objects of one class in one room get equal estimates. This module is the reference (training,
autograd); `model.nn.fast_context` is the folded inference path, equal to it within 1e-5.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from model.data.encoding import EncodedGraph
from model.nn.config import ContextConfig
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
    """One graph (or a batch of graphs) as the v2 network reads it.

    Positions (`room_bld`, `obj_room`, `obj_bld`) index the building and room arrays of the same
    inputs; -1 means none. `*_rows` are the rows of the encoded graph each entry came from.
    """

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
    """The v2 network's inputs for an encoded graph.

    `objects`: which object rows get outputs: `category` (every row with a category, as served)
    or `labelled` (those with ground truth too, for training).
    """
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
        else:  # as the checkpoints before 2.2 were trained: a composite is no type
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


def object_room_mix(x: ContextInputs) -> tuple[np.ndarray, np.ndarray]:
    """`room_type_mix` of each output object's room: int64 [M, K + 1], float32 [M, K + 1]
    (no types, weight 0, for objects without a room)."""
    types, weights = room_type_mix(x)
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
    )


@dataclass(slots=True)
class ContextOutputs:
    """Logits of the three heads (success and room ones calibrated)."""

    distribution: Tensor  # [M, A]
    success: Tensor  # [M, A]
    room: Tensor  # [R, A]


def _padded(h: Tensor, index: Tensor) -> Tensor:
    """Rows `index` of h [K, H]; -1 picks a zero row. index: int64 [M] → [M, H]."""
    table = torch.cat([h, h.new_zeros(1, h.shape[1])])  # [K + 1, H]
    return table.index_select(0, torch.where(index >= 0, index, h.shape[0]))


class ContextNet(nn.Module):
    """The v2 network (module docstring). `forward` takes `ContextInputs` and optional dropout
    masks (`DROPOUT_SITES` → [rows, hidden], already scaled by 1/(1 - p)); without masks, dropout
    is off whatever the mode."""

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
        # softplus(0.5413) = 1: observed objects start as independent (the product rule)
        self.room_observed = nn.Parameter(torch.full((a,), OBSERVED_INIT))
        for name in ("success", "room"):
            self.register_buffer(f"{name}_scale", torch.ones(a))
            self.register_buffer(f"{name}_shift", torch.zeros(a))
        self._slices = category_slices(config)  # bool [C, A]; from the config, not saved

    def forward(self, x: ContextInputs, masks: dict[str, Tensor] | None = None) -> ContextOutputs:
        def drop(h: Tensor, site: str) -> Tensor:
            return h * masks[site].to(h.dtype) if masks is not None else h

        t = torch.as_tensor
        dtype = self.building.weight.dtype  # float64 in training, float32 when served
        bldg_x = t(x.bldg_x).to(dtype)  # [B, F]
        hb = drop(F.relu(self.building(bldg_x)), "building")  # [B, H]
        room_types, room_weights = (t(v) for v in room_type_mix(x))  # [R, K + 1] each
        type_emb = (
            self.room_types(room_types.clamp(min=0)) * room_weights.to(dtype)[..., None]
        ).sum(1)  # [R, H]: the mean of the room's type embeddings; 0 for none
        r = self.room_counts(t(x.room_x).to(dtype)) + type_emb  # [R, H]
        r = r + self.room_from_building(_padded(hb, t(x.room_bld)))
        hr = drop(F.relu(r), "room1")  # [R, H]
        hr = drop(F.relu(self.room_hidden(hr)), "room2")  # [R, H]
        o = self.object_class(t(x.obj_label))  # [M, H]
        o = o + self.object_from_room(_padded(hr, t(x.obj_room)))
        o = o + self.object_from_building(_padded(hb, t(x.obj_bld)))
        ho = drop(F.relu(o), "object1")  # [M, H]
        ho = drop(F.relu(self.object_hidden(ho)), "object2")  # [M, H]
        raw_success = self.success_head(ho)  # [M, A]
        if self.config.class_type_term:
            obj_types, obj_weights = (t(v) for v in object_room_mix(x))  # [M, K + 1] each
            num_types = max(self.config.num_room_types, 1)
            cell = t(x.obj_label)[:, None] * num_types + obj_types.clamp(min=0)  # [M, K + 1]
            term = (self.class_type(cell).to(dtype) * obj_weights.to(dtype)[..., None]).sum(1)
            raw_success = raw_success + term  # [M, A]: the mean cell of the room's types
        success = raw_success * self.success_scale + self.success_shift  # [M, A]
        # Observed hazard per room: sum over its objects of softplus(raw logit), own slice only.
        obj_room = t(x.obj_room)  # [M]
        in_room = obj_room >= 0
        own = self.cat_mask_of(t(x.obj_cat)) & in_room[:, None]  # [M, A]
        contrib = F.softplus(raw_success.detach()) * own  # [M, A]
        observed = hr.new_zeros(hr.shape[0], contrib.shape[1])  # [R, A]
        observed = observed.index_add(0, obj_room.clamp(min=0), contrib)
        hazard = F.softplus(self.room_observed) * observed + F.softplus(self.room_head(hr))
        room = hazard_logit(hazard) * self.room_scale + self.room_shift  # [R, A]
        return ContextOutputs(self.distribution_head(ho), success, room)

    def cat_mask_of(self, category: Tensor) -> Tensor:
        """bool [M, A]: each row's own category slice."""
        return self._slices.index_select(0, category)


OBSERVED_INIT = 0.5413248546129181  # softplus^-1(1)
HAZARD_MIN = 1e-6  # hazards below this are read as this (P ~ 1e-6), keeping the logit finite


def hazard_logit(hazard: Tensor) -> Tensor:
    """logit(1 - exp(-h)) = h + log(1 - exp(-h)), stably, for h >= 0 (clamped at HAZARD_MIN)."""
    h = hazard.clamp(min=HAZARD_MIN)
    return h + torch.log(-torch.expm1(-h))


def category_slices(config: ContextConfig) -> Tensor:
    """bool [C, A]: row c marks category c's outputs (consecutive, `config.category_sizes`)."""
    sizes = config.category_sizes
    mask = torch.zeros(len(sizes), config.num_outputs, dtype=torch.bool)
    start = 0
    for c, size in enumerate(sizes):
        mask[c, start : start + size] = True
        start += size
    return mask


def category_log_softmax(logits: Tensor, category: Tensor, cat_mask: Tensor) -> Tensor:
    """Log-softmax of each row within its category's slice; 0 outside it (autograd-safe).

    logits: [M, A]; category: int64 [M] (each >= 0); cat_mask: bool [C, A] → [M, A].
    """
    mask = cat_mask.index_select(0, category)  # [M, A]
    z = logits.masked_fill(~mask, float("-inf"))  # [M, A]
    logp = z - torch.logsumexp(z, dim=1, keepdim=True)  # [M, A]; -inf outside the slice
    return logp.masked_fill(~mask, 0.0)


@torch.no_grad()
def reference_outputs(
    net: ContextNet, enc: EncodedGraph, layout: LabelLayout, cat_mask: Tensor
) -> dict[str, np.ndarray]:
    """Eval-mode outputs over all N rows (0 where a row has none), as float32 arrays:
    `distribution` [N, A] (per-category softmax), `success` [N, A] and `room` [N, A]
    (probabilities). The yardstick of the fast path's tests."""
    net.eval()
    x = context_inputs(enc, layout, net.config)
    out = net(x)
    n, a = enc.num_nodes, net.config.num_outputs
    mask = cat_mask.index_select(0, torch.as_tensor(x.obj_cat))  # [M, A]
    dist = category_log_softmax(out.distribution, torch.as_tensor(x.obj_cat), cat_mask).exp()
    result = {k: np.zeros((n, a), dtype=np.float32) for k in ("distribution", "success", "room")}
    result["distribution"][x.obj_rows] = (dist * mask).numpy()
    result["success"][x.obj_rows] = (torch.sigmoid(out.success) * mask).numpy()
    result["room"][x.room_rows] = torch.sigmoid(out.room).numpy()
    return result
