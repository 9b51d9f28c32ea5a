"""What a prediction holds: the model's identity, per-node estimates, and the [N, A] arrays of
one forward pass."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from model.nn.explain import Explanation


@dataclass(frozen=True)
class ModelInfo:
    """Which model answered: checkpoint name, version and the SHA-256 of the checkpoint file."""

    name: str
    version: str
    sha256: str


@dataclass
class Prediction:
    """The estimates for the nodes whose class has a category (in input order) and every room."""

    affordances: dict[str, dict[str, float]]  # node id → {affordance: probability}, sums to 1
    categories: dict[str, str]  # node id → category name (same keys as `affordances`)
    classes: dict[str, str]  # node id → resolved class, for every object node with a class
    warnings: list[str] = field(default_factory=list)  # e.g. unknown labels, naming the node
    # node id → {affordance: P(it affords a)} (same keys as `affordances`; not a distribution)
    success: dict[str, dict[str, float]] = field(default_factory=dict)
    # room id → {category: {affordance: P(room holds >= 1 object of it that affords a)}}
    rooms: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    # Whether `rooms` come from a room-level head (v2), not the independence product (v1)
    room_head: bool = False
    # With `use_labels`: node id → "label" | "context" | "label+context" (same keys as affordances)
    sources: dict[str, str] = field(default_factory=dict)
    # With `explain`: node id → its leave-one-out reasons (model.nn.explain)
    explanations: dict[str, Explanation] = field(default_factory=dict)
    # The request's observations, checked: node id → {affordance: afforded}
    observed: dict[str, dict[str, bool]] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Estimates:
    """One forward pass as arrays over the N rows of an encoded graph (0 where none applies)."""

    distribution: np.ndarray  # float64 [N, A]: per-category distributions of category rows
    success: np.ndarray  # float64 [N, A]: success probabilities of category rows
    rooms: np.ndarray  # float64 [N, A]: room-level estimates of room rows
