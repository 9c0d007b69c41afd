"""The log-likelihood each model is fit to in the parameter update (paper §3 "Param update", eq. 2-4):
log pi_C(tau | g), log pi_E(a, STOP | tau, o) per segment, log q(tau | a_seg, a_next, g).

Each is an `Objective`: called with (model, batch of examples) it returns per-example log-likelihoods (B,);
its `size` of one example (about its padded length) lets `sl3.train.fit` batch examples of similar size.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import torch


@dataclass(frozen=True)
class Objective:
    """A model's per-example log-likelihood and the size of one example (for length-bucketed batches);
    ``train`` (optional): what the training batches fit instead, where it differs from what the dev split
    measures (a class-balanced executor, `sl3.train.action_balance`)."""

    log_likelihood: Callable[[Any, Sequence[Any]], torch.Tensor]
    size: Callable[[Any], int]
    train: Callable[[Any, Sequence[Any]], torch.Tensor] | None = None

    def __call__(self, model: Any, batch: Sequence[Any]) -> torch.Tensor:
        return self.log_likelihood(model, batch)


def _controller(model: Any, batch: Sequence[Any]) -> torch.Tensor:
    return model.log_likelihood([b.goal for b in batch], [list(b.plan) for b in batch])


def _proposal(model: Any, batch: Sequence[Any]) -> torch.Tensor:
    views = [b.view for b in batch]
    return model.log_likelihood([b.goal for b in batch], [list(b.segment) for b in batch],
                                [None if b.next_segment is None else list(b.next_segment) for b in batch],
                                [b.description for b in batch], None if all(v is None for v in views) else views)


# pi_C's target is the whole plan: its length in characters tracks its token count
controller_ll = Objective(_controller, lambda b: sum(len(t) for t in b.plan))
# q's source holds the segment's and the next segment's actions
proposal_ll = Objective(_proposal, lambda b: len(b.segment) + len(b.next_segment or ()))


def executor_ll(store: Any, token_weights: torch.Tensor | None = None) -> Objective:
    """pi_E's eq. 1 over segment examples whose observations `store` holds; with ``token_weights`` (by target
    id) the training batches fit the weighted sum instead, the dev split still eq. 1."""

    def ll(model: Any, batch: Sequence[Any], weights: torch.Tensor | None = None) -> torch.Tensor:
        return model.log_likelihood([b.description for b in batch], [list(b.actions) for b in batch],
                                    [store.segment(b.episode_id, b.start, len(b.actions)) for b in batch],
                                    token_weights=weights)

    def weighted(model: Any, batch: Sequence[Any]) -> torch.Tensor:
        return ll(model, batch, token_weights)

    return Objective(ll, lambda b: len(b.actions), weighted if token_weights is not None else None)
