"""From demonstrations, segmentations and labels to the training examples of each model, and the
log-likelihood each model is fit to on them (paper §3 "Param update": eq. 1's terms, summed in eq. 2-4).

A segmentation of a demonstration is its `boundaries` (sorted action indices 0 < i < n where a new
segment starts) and, once known, one `label` (a description) per segment. Annotated demonstrations keep
their given descriptions; unannotated ones get the labels of the proposal model q (paper §3, "Labeling").

The objectives: log pi_C(tau | g) per plan and log pi_E(a, STOP | tau, o) per segment (the two factors of
eq. 1), log q(tau | a_seg, a_next, g) per segment (§3 "Labeling": q is fit where labels are known). Each is an `Objective`: called with (model, batch of
examples) it returns per-example log-likelihoods (B,); its `size` of one example (about its padded length)
lets `sl3.train.fit` batch examples of similar size.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Collection, Sequence

import torch

from sl3.interface import ActionSpec, Demonstration, ObservationSource, ObservationSpec
from sl3.segmentation.io import Segmentation


# what the agent sees, in words, where each of the given segments (start, end) of a demonstration ends; None
# for a segment whose view q is not shown (q's `model.q_view`, `model.q_view_segments`)
ViewsOf = Callable[[Demonstration, Sequence[tuple[int, int]]], list[str | None]]


def gold_segmentation(d: Demonstration, with_labels: bool = True) -> Segmentation:
    return Segmentation(d.demo_id, len(d.actions), d.gold_boundaries,
                        d.descriptions if with_labels else None, "gold")


def relabel(s: Segmentation, labels: Sequence[str] | None, method: str | None = None) -> Segmentation:
    """The same boundaries with new labels (one per segment)."""
    if labels is not None and len(labels) != s.num_segments:
        raise ValueError(f"{s.demo_id}: {len(labels)} labels for {s.num_segments} segments")
    return Segmentation(s.demo_id, s.n_actions, s.boundaries, None if labels is None else tuple(labels),
                        method or s.method)


@dataclass(frozen=True)
class SegmentExample:
    """pi_E's example: a description and the actions of one segment, with where its observations are."""

    description: str
    actions: tuple[ActionSpec, ...]
    episode_id: str  # where its observations are (Demonstration.episode_id)
    start: int  # index of the segment's first action in the episode


@dataclass(frozen=True)
class PlanExample:
    """pi_C's example: a goal and its plan."""

    goal: str
    plan: tuple[str, ...]


@dataclass(frozen=True)
class ProposalExample:
    """q's example: goal, a segment's actions, the next segment's actions (or None), its description, and
    what the agent sees where the segment ends (None unless q reads it)."""

    goal: str
    segment: tuple[ActionSpec, ...]
    next_segment: tuple[ActionSpec, ...] | None
    description: str
    view: str | None = None


def segment_examples(d: Demonstration, s: Segmentation) -> list[SegmentExample]:
    if s.labels is None:
        raise ValueError(f"{d.demo_id}: segmentation has no labels")
    specs = d.actions
    return [SegmentExample(lab, specs[a:b], d.episode_id, a) for (a, b), lab in zip(s.segments(), s.labels)]


def plan_example(d: Demonstration, s: Segmentation) -> PlanExample:
    if s.labels is None:
        raise ValueError(f"{d.demo_id}: segmentation has no labels")
    return PlanExample(d.goal, s.labels)


ProposalInput = tuple[str, tuple[ActionSpec, ...], tuple[ActionSpec, ...] | None, str | None]


def proposal_inputs(d: Demonstration, s: Segmentation, views: ViewsOf | None = None) -> list[ProposalInput]:
    """(goal, segment actions, next segment actions, view) for every segment of a demonstration; the view
    (what the agent sees where the segment ends) from ``views`` (q with `model.q_view`), else None."""
    specs = d.actions
    spans = s.segments()
    seen = views(d, spans) if views is not None else [None] * len(spans)
    out = []
    for i, (a, b) in enumerate(spans):
        nxt = specs[spans[i + 1][0] : spans[i + 1][1]] if i + 1 < len(spans) else None
        out.append((d.goal, specs[a:b], nxt, seen[i]))
    return out


def proposal_examples(d: Demonstration, s: Segmentation, views: ViewsOf | None = None) -> list[ProposalExample]:
    if s.labels is None:
        raise ValueError(f"{d.demo_id}: segmentation has no labels")
    return [ProposalExample(g, seg, nxt, lab, view)
            for (g, seg, nxt, view), lab in zip(proposal_inputs(d, s, views), s.labels)]


def store_views(store: ObservationSource, spec: ObservationSpec,
                only_actions: Collection[str] | None = None) -> ViewsOf:
    """`ViewsOf` reading the observation after a segment's last action (row `end` of the demo's observations)
    of `store`, clamped to the last row as `ObservationSource.segment` is (a domain may record none after the
    last action). With `only_actions`, a segment gets its view only where every one of its actions is named
    there (`model.q_view_segments=navigation`: the domain's navigation actions), else None.
    Each (episode, step) is described once: the observations do not change during training, and every update
    phase and labelling pass asks again for the same segment ends."""
    seen: dict[tuple[str, int], str | None] = {}

    def shown(d: Demonstration, a: int, b: int) -> bool:
        return only_actions is None or all(x.action in only_actions for x in d.actions[a:b])

    def views(d: Demonstration, spans: Sequence[tuple[int, int]]) -> list[str | None]:
        ends = [b if shown(d, a, b) else None for a, b in spans]
        new = sorted({t for t in ends if t is not None and (d.episode_id, t) not in seen})
        if new:
            rows = store.demo(d.episode_id).select(torch.as_tensor(new, dtype=torch.long))
            seen.update(((d.episode_id, t), spec.describe_view(f, m))
                        for t, f, m in zip(new, rows.obs_feats, rows.obs_mask))
        return [None if t is None else seen[(d.episode_id, t)] for t in ends]

    return views


def q_views(model: Any, store: ObservationSource, domain: Any) -> ViewsOf | None:
    """What a q trained under `model` (a `sl3.train.config.ModelConfig`) reads of `store`'s observations:
    None without `q_view`; with `q_view_segments` "navigation", views of the domain's navigation segments only."""
    if not model.q_view:
        return None
    nav = set(domain.language.navigation_actions) if model.q_view_segments == "navigation" else None
    return store_views(store, domain.observation_spec, nav)


# ------------------------------------------------------------------------------------------ objectives


@dataclass(frozen=True)
class Objective:
    """A model's per-example log-likelihood and the size of one example (for length-bucketed batches)."""

    log_likelihood: Callable[[Any, Sequence[Any]], torch.Tensor]
    size: Callable[[Any], int]

    def __call__(self, model: Any, batch: Sequence[Any]) -> torch.Tensor:
        return self.log_likelihood(model, batch)


def _controller(model: Any, batch: Sequence[PlanExample]) -> torch.Tensor:
    return model.log_likelihood([b.goal for b in batch], [list(b.plan) for b in batch])


def _proposal(model: Any, batch: Sequence[ProposalExample]) -> torch.Tensor:
    views = [b.view for b in batch]
    return model.log_likelihood([b.goal for b in batch], [list(b.segment) for b in batch],
                                [None if b.next_segment is None else list(b.next_segment) for b in batch],
                                [b.description for b in batch], None if all(v is None for v in views) else views)


# pi_C's target is the whole plan: its length in characters tracks its token count
controller_ll = Objective(_controller, lambda b: sum(len(t) for t in b.plan))
# q's source holds the segment's and the next segment's actions
proposal_ll = Objective(_proposal, lambda b: len(b.segment) + len(b.next_segment or ()))


def executor_ll(store: ObservationSource) -> Objective:
    """pi_E's eq. 1 over segment examples whose observations `store` holds."""

    def ll(model: Any, batch: Sequence[SegmentExample]) -> torch.Tensor:
        return model.log_likelihood([b.description for b in batch], [list(b.actions) for b in batch],
                                    [store.segment(b.episode_id, b.start, len(b.actions)) for b in batch])

    return Objective(ll, lambda b: len(b.actions))
