"""Per-category outputs: which of the concatenated affordance outputs belong to each category,
and the softmax within a node's own category."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor


def category_mask(sizes: Sequence[int]) -> Tensor:
    """bool [C, A]: row c marks category c's outputs (consecutive, `sizes[c]` of them)."""
    mask = torch.zeros(len(sizes), sum(sizes), dtype=torch.bool)
    start = 0
    for c, size in enumerate(sizes):
        mask[c, start : start + size] = True
        start += size
    return mask


def category_log_softmax(logits: Tensor, category: Tensor, cat_mask: Tensor) -> Tensor:
    """Log-softmax of logits [N, A] within each row's category slice (category int64 [N], -1:
    none; cat_mask bool [C, A]); 0 outside it."""
    has_cat = (category >= 0)[:, None]  # [N, 1]
    mask = cat_mask.index_select(0, category.clamp(min=0)) & has_cat  # [N, A]
    # Rows without a category get a full mask so the log-sum-exp stays finite.
    z = logits.masked_fill(~(mask | ~has_cat), float("-inf"))  # [N, A]
    logp = z - torch.logsumexp(z, dim=1, keepdim=True)  # [N, A]; -inf outside the slice
    return logp.masked_fill(~mask, 0.0)


def category_softmax(logits: Tensor, category: Tensor, cat_mask: Tensor) -> Tensor:
    """Softmax of each row within its own category's slice; 0 outside it and on rows without
    a category (same arguments as `category_log_softmax`)."""
    has_cat = (category >= 0)[:, None]  # [N, 1]
    mask = cat_mask.index_select(0, category.clamp(min=0)) & has_cat  # [N, A]
    z = logits.masked_fill(~mask, float("-inf"))  # [N, A]
    row_max = z.amax(dim=1, keepdim=True).masked_fill(~has_cat, 0.0)  # [N, 1]
    e = (z - row_max).exp()  # [N, A]: exp(-inf) = 0 outside the slice
    return e / e.sum(dim=1, keepdim=True).clamp(min=torch.finfo(e.dtype).tiny)
