"""Fine labels as evidence: a node whose label names an annotated sub-category moves its estimate.

The annotation is pooled with the context estimate (a logarithmic opinion pool):

    log p(a) = (1 - w) · log p_context(a) + w · log q(a) + const,
    q = (annotation + ε) / (1 + A·ε)

`source` says what decided a node: `label`, `label+context` or `context`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from scipy.special import expit, softmax

from model.taxonomy.raw_mapping import LabelSource, RawMapping

DEFAULT_WEIGHT = 0.9
# Fitted on the validation split with every raw name hidden from the mapping (reports/labels.md).
DEFAULT_OPEN_VOCAB_WEIGHT = 0.5
DEFAULT_FLOOR = 1e-3


class Source(StrEnum):
    """Where a node's estimate came from."""

    LABEL = "label"
    CONTEXT = "context"
    BOTH = "label+context"


class LabelEvidenceError(ValueError):
    """An invalid label-evidence setting; the message names it."""


@dataclass(frozen=True, slots=True)
class LabelConfig:
    """How strongly annotated labels count against the context (see the module docstring)."""

    weight: float = DEFAULT_WEIGHT
    open_vocab_weight: float = DEFAULT_OPEN_VOCAB_WEIGHT
    floor: float = DEFAULT_FLOOR

    def __post_init__(self) -> None:
        problems = [
            f"{name}={value!r} must be within [0, 1]"
            for name, value in (
                ("weight", self.weight),
                ("open_vocab_weight", self.open_vocab_weight),
            )
            if not 0.0 <= value <= 1.0
        ]
        if not 0.0 < self.floor < 1.0:
            problems.append(f"floor={self.floor!r} must be within (0, 1)")
        if problems:
            raise LabelEvidenceError("invalid LabelConfig: " + "; ".join(problems))


@dataclass(frozen=True, slots=True)
class Evidence:
    """The annotation a node's label gives: its name, affordances and distribution."""

    text: str  # the label as the node gave it
    name: str  # the annotated raw name it resolved to (itself, or the open-vocabulary match)
    affordances: tuple[str, ...]  # annotated affordances, category order
    vector: tuple[float, ...]  # the annotation normalized, over the category's affordances
    weight: float  # w of the pool
    similarity: float | None = None  # open-vocabulary matches only

    @property
    def source(self) -> Source:
        """`label` when the mapping's own annotation names one affordance, else `label+context`."""
        exact_single = self.similarity is None and len(self.affordances) == 1
        return Source.LABEL if exact_single else Source.BOTH


def node_evidence(
    label: str,
    raw_label: str | None,
    cls: str,
    mapping: RawMapping,
    affordance_names: Sequence[str],
    config: LabelConfig,
) -> Evidence | None:
    """The annotation `label` (first) or `raw_label` names for a node of class `cls`, or None."""
    found: Evidence | None = None
    for text in (label, raw_label):
        if not text:
            continue
        res = mapping.resolve(text)
        if res.cls != cls or res.affordance is None:
            continue
        names = tuple(a for a, p in zip(affordance_names, res.affordance, strict=True) if p > 0)
        if res.source is LabelSource.OPEN_VOCAB:
            if found is None:
                name = res.match or text
                found = Evidence(
                    text, name, names, res.affordance, config.open_vocab_weight, res.similarity
                )
            continue
        return Evidence(text, text, names, res.affordance, config.weight)
    return found


def pool(
    context: np.ndarray, annotation: np.ndarray, weight: np.ndarray, floor: float
) -> np.ndarray:
    """Logarithmic pool of context [..., A] with annotation [..., A] at weight [...];
    float64 [..., A]."""
    ctx = np.maximum(np.asarray(context, dtype=np.float64), np.finfo(np.float64).tiny)
    ann = np.asarray(annotation, dtype=np.float64)
    q = (ann + floor) / (1.0 + ann.shape[-1] * floor)  # [..., A], sums to 1
    w = np.asarray(weight, dtype=np.float64)[..., None]  # [..., 1]
    out: np.ndarray = softmax((1.0 - w) * np.log(ctx) + w * np.log(q), axis=-1)  # [..., A]
    return out


def pool_bernoulli(
    success: np.ndarray, afforded: np.ndarray, weight: np.ndarray, floor: float
) -> np.ndarray:
    """The same pool on success [..., A] in [0, 1], with afforded bool [..., A], weight [...]."""
    eps = np.finfo(np.float64).eps
    s = np.clip(np.asarray(success, dtype=np.float64), eps, 1.0 - eps)
    b = np.where(np.asarray(afforded, dtype=bool), 1.0 - floor, floor)  # [..., A]
    w = np.asarray(weight, dtype=np.float64)[..., None]
    logit = (1.0 - w) * np.log(s / (1.0 - s)) + w * np.log(b / (1.0 - b))
    out: np.ndarray = expit(logit)
    return out


@dataclass
class LabelResult:
    """What label evidence did to a prediction: per node its evidence and source."""

    evidence: dict[str, Evidence] = field(default_factory=dict)  # node id → its evidence
    sources: dict[str, str] = field(default_factory=dict)  # node id → Source value


def apply_label_evidence(
    affordances: dict[str, dict[str, float]],
    labels: Mapping[str, tuple[str, str | None, str]],
    mapping: RawMapping,
    config: LabelConfig,
    success: dict[str, dict[str, float]] | None = None,
) -> LabelResult:
    """Pool each node's distribution (in place) with its label's annotation, if it has one."""
    result = LabelResult()
    found: dict[tuple[str, str | None, str, tuple[str, ...]], Evidence | None] = {}
    # Nodes with evidence, grouped by their affordance names (one pool call per category).
    groups: dict[tuple[str, ...], list[str]] = {}
    context = Source.CONTEXT.value
    for nid, dist in affordances.items():
        label, raw_label, cls = labels[nid]
        names = tuple(dist)
        key = (label, raw_label, cls, names)
        if key in found:
            ev = found[key]
        else:
            ev = found[key] = node_evidence(label, raw_label, cls, mapping, names, config)
        if ev is None:
            result.sources[nid] = context
            continue
        result.evidence[nid] = ev
        result.sources[nid] = ev.source.value
        groups.setdefault(names, []).append(nid)
    for names, ids in groups.items():
        evs = [result.evidence[i] for i in ids]
        ctx = np.asarray([list(affordances[i].values()) for i in ids])  # [K, A]
        ann = np.asarray([e.vector for e in evs])  # [K, A]
        w = np.asarray([e.weight for e in evs])  # [K]
        pooled = pool(ctx, ann, w, config.floor).tolist()  # [K, A]
        for nid, row in zip(ids, pooled, strict=True):
            affordances[nid] = dict(zip(names, row, strict=True))
        if success is None:
            continue
        for nid, ev in zip(ids, evs, strict=True):
            s = success.get(nid)
            if s is None:
                continue
            s_names = tuple(s)
            afforded = np.asarray([a in ev.affordances for a in s_names])
            vals = np.fromiter(s.values(), dtype=np.float64, count=len(s_names))
            out = pool_bernoulli(vals, afforded, np.asarray(ev.weight), config.floor)
            success[nid] = dict(zip(s_names, out.tolist(), strict=True))
    return result
