"""The inference path of the v2 network: `ContextNet`'s eval-mode forward, folded.

`FastContextNet.from_state_dict` (a checkpoint's weights) or `from_network` (an eval-mode
`ContextNet`) turns the weights into plain transposed matrices, with both object heads in one.
The object MLP's room and building terms are projected once per room and per building rather
than once per object, and the object MLP runs once per distinct (class, room, building): every
object of one class in one room has the same inputs, hence the same outputs (the room's
observed hazard counts each distinct row times its multiplicity). It reads the same
`ContextInputs` as the reference and equals it within float32 rounding (tests: 1e-5).
Neither torch_geometric nor the reference module's autograd is needed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from model.data.encoding import EncodedGraph
from model.nn.config import ContextConfig
from model.nn.context import (
    ContextInputs,
    LabelLayout,
    category_slices,
    context_inputs,
    hazard_logit,
    object_room_mix,
    room_type_mix,
)

__all__ = ["ContextResult", "FastContextNet", "expected_state_shapes"]


class FastContextError(ValueError):
    """The weights do not fit the v2 network's config; the message lists what is wrong."""


def expected_state_shapes(config: ContextConfig) -> dict[str, tuple[int, ...]]:
    """Every key of `ContextNet(config).state_dict()` and its shape."""
    h, a = config.hidden, config.num_outputs
    f = config.count_columns + 1
    t = max(config.num_room_types, 1)
    shapes: dict[str, tuple[int, ...]] = {}
    for name, (d_in, d_out, bias) in {
        "building": (f, h, True),
        "room_counts": (f, h, True),
        "room_from_building": (h, h, False),
        "room_hidden": (h, h, True),
        "room_head": (h, a, True),
        "object_from_room": (h, h, True),
        "object_from_building": (h, h, False),
        "object_hidden": (h, h, True),
        "distribution_head": (h, a, True),
        "success_head": (h, a, True),
    }.items():
        shapes[f"{name}.weight"] = (d_out, d_in)
        if bias:
            shapes[f"{name}.bias"] = (d_out,)
    shapes["room_types.weight"] = (t, h)
    shapes["object_class.weight"] = (config.num_classes, h)
    shapes["room_observed"] = (a,)
    if config.class_type_term:
        shapes["class_type.weight"] = (config.num_classes * t, a)
    for head in ("success", "room"):
        shapes[f"{head}_scale"] = (a,)
        shapes[f"{head}_shift"] = (a,)
    return shapes


@dataclass(slots=True)
class ContextResult:
    """Outputs for one graph: logits of the objects with a category and of every room."""

    inputs: ContextInputs
    distribution: Tensor  # float32 [M, A] logits (softmax within the object's category slice)
    success: Tensor  # float32 [M, A] calibrated logits
    room: Tensor  # float32 [R, A] calibrated logits


def _f32(t: Tensor) -> Tensor:
    return t.detach().to(torch.float32).contiguous()


class FastContextNet:
    """Inference-only v2 forward pass over folded weights."""

    def __init__(self, config: ContextConfig, state: Mapping[str, Tensor]):
        self.config = config
        w = {k: _f32(v) for k, v in state.items()}
        t = torch.t
        self.num_outputs = config.num_outputs
        self.w_building, self.b_building = t(w["building.weight"]).contiguous(), w["building.bias"]
        self.w_room_counts = t(w["room_counts.weight"]).contiguous()
        self.b_room_counts = w["room_counts.bias"]
        # Row -1 (no type) looks up the zero row appended at the end, `no_type`.
        self.room_types = torch.cat([w["room_types.weight"], torch.zeros(1, config.hidden)])
        self.no_type = self.room_types.shape[0] - 1
        self.w_room_bld = t(w["room_from_building.weight"]).contiguous()
        self.w_room_hidden = t(w["room_hidden.weight"]).contiguous()
        self.b_room_hidden = w["room_hidden.bias"]
        self.w_room_head = t(w["room_head.weight"]).contiguous()  # [H, A]
        self.b_room_head = w["room_head.bias"]
        self.observed_weight = torch.nn.functional.softplus(w["room_observed"])  # [A]
        self.room_scale, self.room_shift = w["room_scale"], w["room_shift"]
        self.cat_mask = category_slices(config)  # bool [C, A]
        self.object_class = w["object_class.weight"]  # [classes, H]
        self.w_obj_room = t(w["object_from_room.weight"]).contiguous()
        self.b_obj_room = w["object_from_room.bias"]
        self.w_obj_bld = t(w["object_from_building.weight"]).contiguous()
        self.w_obj_hidden = t(w["object_hidden.weight"]).contiguous()
        self.b_obj_hidden = w["object_hidden.bias"]
        self.success_scale, self.success_shift = w["success_scale"], w["success_shift"]
        # Both object heads in one matmul: [H, 2A] = [distribution | raw success].
        self.w_heads = torch.cat(
            [t(w["distribution_head.weight"]), t(w["success_head.weight"])], dim=1
        ).contiguous()
        self.b_heads = torch.cat([w["distribution_head.bias"], w["success_head.bias"]]).contiguous()
        # [classes * types, A], or None: the success logit per (class, room type)
        self.class_type = w["class_type.weight"] if config.class_type_term else None
        self.num_types = max(config.num_room_types, 1)

    @classmethod
    def from_state_dict(
        cls, state: Mapping[str, Tensor], config: ContextConfig, strict: bool = False
    ) -> FastContextNet:
        """Fold a `ContextNet.state_dict()`. Every missing key or misshapen tensor is reported
        at once; with `strict`, so is every key the network would not have."""
        expected = expected_state_shapes(config)
        problems = []
        for key, shape in expected.items():
            v = state.get(key)
            if not isinstance(v, Tensor):
                problems.append(f"{key}: missing")
            elif tuple(v.shape) != shape:
                problems.append(f"{key}: shape {tuple(v.shape)}, expected {shape}")
            elif not bool(torch.isfinite(v).all()):
                problems.append(f"{key}: not finite")
        if strict:
            problems += [f"{key!s}: unexpected key" for key in state if key not in expected]
        if problems:
            raise FastContextError(f"state dict does not fit {config}: " + "; ".join(problems[:20]))
        return cls(config, state)

    @classmethod
    def from_network(cls, net: torch.nn.Module) -> FastContextNet:
        """Fold a `ContextNet` (its current weights and calibration buffers)."""
        config = getattr(net, "config", None)
        if not isinstance(config, ContextConfig):
            raise FastContextError(f"expected a ContextNet, got {type(net).__name__}")
        return cls.from_state_dict(net.state_dict(), config, strict=True)

    def forward_inputs(self, x: ContextInputs) -> ContextResult:
        """Logits for inputs built by `context_inputs` (same config)."""
        a = self.num_outputs
        with torch.inference_mode():
            bldg_x = torch.from_numpy(x.bldg_x)  # [B, F]
            hb = torch.addmm(self.b_building, bldg_x, self.w_building).relu_()  # [B, H]
            hb_pad = torch.cat([hb, hb.new_zeros(1, hb.shape[1])])  # [B + 1, H]
            nb = hb.shape[0]

            def pad_index(index: np.ndarray, size: int) -> Tensor:
                return torch.from_numpy(np.where(index >= 0, index, size))

            room_bld = pad_index(x.room_bld, nb)  # [R]
            r = torch.addmm(self.b_room_counts, torch.from_numpy(x.room_x), self.w_room_counts)
            types, weights = room_type_mix(x)  # [R, K + 1] each; -1 picks the zero row
            emb = self.room_types.index_select(0, pad_index(types.ravel(), self.no_type))
            emb = emb.view(*types.shape, self.room_types.shape[1])  # [R, K + 1, H]
            r += (emb * torch.from_numpy(weights)[..., None]).sum(1)
            r += (hb_pad @ self.w_room_bld).index_select(0, room_bld)  # [R, H]
            hr = torch.addmm(self.b_room_hidden, r.relu_(), self.w_room_hidden).relu_()  # [R, H]
            unseen = torch.nn.functional.softplus(
                torch.addmm(self.b_room_head, hr, self.w_room_head)
            )  # [R, A]: hazard of objects not observed
            m = len(x.obj_rows)
            if m == 0:
                empty = torch.zeros(0, a)
                return ContextResult(x, empty, empty.clone(), self._room_logits(unseen))
            # Objects with equal (class, room, building) have equal outputs: run each once.
            nr = hr.shape[0]
            key = (x.obj_label * (nr + 1) + (x.obj_room + 1)) * (nb + 1) + (x.obj_bld + 1)
            _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
            hr_pad = torch.cat([hr, hr.new_zeros(1, hr.shape[1])])  # [R + 1, H]
            room_proj = torch.addmm(self.b_obj_room, hr_pad, self.w_obj_room)  # row R: the bias
            bld_proj = hb_pad @ self.w_obj_bld  # [B + 1, H]; row B is zero
            label = torch.from_numpy(x.obj_label[first])
            o = self.object_class.index_select(0, label)  # [U, H]
            o += room_proj.index_select(0, pad_index(x.obj_room[first], nr))
            o += bld_proj.index_select(0, pad_index(x.obj_bld[first], nb))
            ho = torch.addmm(self.b_obj_hidden, o.relu_(), self.w_obj_hidden).relu_()  # [U, H]
            heads = torch.addmm(self.b_heads, ho, self.w_heads)  # [U, 2A]
            if self.class_type is not None:
                obj_types, obj_weights = object_room_mix(x)  # [M, K + 1] each
                obj_types, obj_weights = obj_types[first], obj_weights[first]  # [U, K + 1]
                cells = x.obj_label[first][:, None] * self.num_types + np.maximum(obj_types, 0)
                rows = self.class_type.index_select(0, torch.from_numpy(cells.ravel()))
                w = torch.from_numpy(obj_weights)[..., None]  # [U, K + 1, 1]; 0 on no type
                heads[:, a:] += (rows.view(*cells.shape, a) * w).sum(1)  # the mean cell
            # Observed hazard: each distinct row's softplus(raw success), times its multiplicity,
            # summed into its room (own category slice only; row R collects the roomless).
            inverse = inverse.reshape(-1)
            mult = torch.from_numpy(np.bincount(inverse, minlength=len(first)).astype(np.float32))
            own = self.cat_mask.index_select(0, torch.from_numpy(x.obj_cat[first]))  # [U, A]
            contrib = torch.nn.functional.softplus(heads[:, a:]) * own * mult[:, None]  # [U, A]
            observed = torch.zeros(nr + 1, a).index_add_(
                0, pad_index(x.obj_room[first], nr), contrib
            )[:nr]  # [R, A]
            room = self._room_logits(self.observed_weight * observed + unseen)
            heads = heads.index_select(0, torch.from_numpy(inverse))  # [M, 2A]
            success = heads[:, a:] * self.success_scale + self.success_shift
            return ContextResult(x, heads[:, :a], success, room)

    def _room_logits(self, hazard: Tensor) -> Tensor:
        """Calibrated logits of P(room holds one) = 1 - exp(-hazard). hazard: [R, A]."""
        return hazard_logit(hazard) * self.room_scale + self.room_shift

    def forward_encoded(self, enc: EncodedGraph, layout: LabelLayout) -> ContextResult:
        """Logits for an encoded graph."""
        return self.forward_inputs(context_inputs(enc, layout, self.config))
