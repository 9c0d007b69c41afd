"""The log-likelihood each model is fit to in the parameter update (paper §3 "Param update", eq. 2-4):
log pi_C(tau | g), log pi_E(a, STOP | tau, o) per segment, log q(tau | a_seg, a_next, g).

Each takes (model, batch of examples) and returns per-example log-likelihoods (B,)."""

from __future__ import annotations

from typing import Any, Callable, Sequence

import torch


def controller_ll(model: Any, batch: Sequence[Any]) -> torch.Tensor:
    return model.log_likelihood([b.goal for b in batch], [list(b.plan) for b in batch])


def proposal_ll(model: Any, batch: Sequence[Any]) -> torch.Tensor:
    return model.log_likelihood([b.goal for b in batch], [list(b.segment) for b in batch],
                                [None if b.next_segment is None else list(b.next_segment) for b in batch],
                                [b.description for b in batch])


def executor_ll(store: Any) -> Callable[[Any, Sequence[Any]], torch.Tensor]:
    def fn(model: Any, batch: Sequence[Any]) -> torch.Tensor:
        return model.log_likelihood([b.description for b in batch], [list(b.actions) for b in batch],
                                    [store.segment(b.episode_id, b.start, len(b.actions)) for b in batch])

    return fn
