"""Per-category outputs: the masks and the softmax within a node's own category."""

from __future__ import annotations

import pytest
import torch

from model.nn.categories import category_log_softmax, category_mask, category_softmax


def test_mask_marks_consecutive_slices() -> None:
    mask = category_mask([3, 2, 3])
    assert mask.shape == (3, 8)
    assert mask.sum(1).tolist() == [3, 2, 3]
    assert mask[1].nonzero().flatten().tolist() == [3, 4]


@pytest.mark.parametrize(
    ("categories", "expected_nonzero"),
    [([0, 1, 2, 3], [3, 3, 3, 3]), ([-1, 0, -1], [0, 3, 0])],
)
def test_softmax_normalizes_within_own_slice(
    categories: list[int], expected_nonzero: list[int]
) -> None:
    mask = category_mask([3, 3, 3, 3])
    logits = torch.randn(len(categories), 12, generator=torch.Generator().manual_seed(0))
    probs = category_softmax(logits, torch.tensor(categories), mask)
    logp = category_log_softmax(logits, torch.tensor(categories), mask)
    assert (probs > 0).sum(1).tolist() == expected_nonzero
    for i, c in enumerate(categories):
        if c >= 0:
            assert float(probs[i, 3 * c : 3 * c + 3].sum()) == pytest.approx(1.0, abs=1e-6)
            assert torch.allclose(logp[i].exp() * mask[c], probs[i], atol=1e-6)
        else:
            assert not probs[i].any() and not logp[i].any()


def test_log_softmax_is_autograd_safe() -> None:
    mask = category_mask([3, 3])
    z = torch.randn(4, 6, requires_grad=True)
    logp = category_log_softmax(z, torch.tensor([0, 1, -1, 0]), mask)
    logp.sum().backward()
    assert z.grad is not None and torch.isfinite(z.grad).all()
