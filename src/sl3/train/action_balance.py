"""Class-balanced weights for pi_E's training tokens (`optim.action_balance`; off by default, not in the paper).

Most of a demonstration is one action: in ALFRED MoveAhead is 62% of the navigation steps, and a tiny pi_E
trained on eq. 1 predicts it almost whatever the observation says, so its turns are rarely right
(docs/evaluation.md, "Why pi_E's Go to steps fail"). With exponent alpha each target token id c of the
training segments (actions' tokens and STOP) is weighted w_c = k * n_c^-alpha, where n_c counts c over the
phase's training segments and k makes the mean weight over those tokens 1, so the loss keeps eq. 1's scale.
alpha = 0 is eq. 1; alpha = 1 gives every id the same total weight. The dev objective (early stopping) and the
DP's scores stay eq. 1: the weights change what is fit, not what is measured.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from typing import Any

import torch
from torch import Tensor


def target_token_counts(model: Any, segments: Iterable[Sequence[Any]]) -> Counter[int]:
    """How often each target id occurs in the given segments' actions (each segment one STOP too)."""
    counts: Counter[int] = Counter()
    for seg in segments:
        for a in seg:
            counts.update(model.codec.step_tokens(a))
        counts[model.codec.stop_id] += 1
    return counts


def balance_weights(counts: Counter[int], alpha: float, size: int) -> Tensor:
    """Weights (size,) by target id: n_c^-alpha scaled to mean 1 over the counted tokens; 1 for ids not counted."""
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha must be in [0, 1], got {alpha}")
    w = torch.ones(size, dtype=torch.float32)
    if not counts:
        return w
    ids = torch.tensor(sorted(counts), dtype=torch.long)
    n = torch.tensor([counts[int(i)] for i in ids], dtype=torch.float64)
    raw = n.pow(-alpha)
    raw = raw * n.sum() / (raw * n).sum()
    w[ids] = raw.float()
    return w


def executor_token_weights(model: Any, segments: Iterable[Sequence[Any]], alpha: float) -> Tensor | None:
    """The weights for these training segments, or None for alpha = 0 (eq. 1 unchanged)."""
    if alpha == 0.0:
        return None
    counts = target_token_counts(model, segments)
    # no segments (a phase with nothing to fit, which `fit` skips) gives all-ones weights, not an error
    return balance_weights(counts, alpha, max(counts, default=model.codec.stop_id) + 1)
