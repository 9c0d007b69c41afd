"""The paper's baselines (§4 "Baselines and comparisons"), trained with the same machinery as (SL)^3.

- seq2seq: a flat goal-conditioned policy pi(a | o, g) on the (goal, demonstration) pairs of D and D_ann,
  parameterised like pi_E: the "description" is the goal and the one segment is the whole demonstration.
- seq2seq2seq: pi_C trained on the annotated plans, and pi_E mapping the *complete* description sequence
  to the *complete* action sequence (annotated demos only; no alignment, no segmentation).
Both act through the hierarchical interface with a one-step plan: seq2seq's step is the goal itself,
seq2seq2seq's the controller's whole plan joined into one text.
"""

from __future__ import annotations

from collections.abc import Sequence

from sl3.domain import Demonstration
from sl3.policies.base import ExecutorLimits, Policy
from sl3.policies.registry import register_policy

PLAN_JOINER = " ; "


def join_plan(plan: Sequence[str]) -> str:
    """seq2seq2seq's executor input: the whole plan as one text."""
    return PLAN_JOINER.join(plan)


class FlatPolicy(Policy):
    """A policy whose executor acts out the whole task from one description (paper §4's baselines are
    always trained with 100% of the annotations)."""

    algorithm = "whole_demo"
    flat = True
    default_fraction = 1.0
    batch_divisor = 4
    executor_limits = ExecutorLimits(max_description_len=128, max_steps=300)
    trains_on_annotated_only = False

    def describe(self, goal: str, prefix: Sequence[str]) -> str:
        # the one step is the whole task, whatever the prefix
        return self.first_step(goal)

    def next_description(self, goal: str, plan: Sequence[str]) -> str | None:
        return None if plan else self.first_step(goal)

    def first_step(self, goal: str) -> str:
        raise NotImplementedError


@register_policy("seq2seq")
class Seq2SeqPolicy(FlatPolicy):
    model_names = ("executor",)

    def first_step(self, goal: str) -> str:
        return goal

    def whole_demo_description(self, demo: Demonstration) -> str:
        return demo.goal

    def executor_texts(self, demos: Sequence[Demonstration], annotated: frozenset[str]) -> list[str] | None:
        return [d.goal for d in demos]


@register_policy("seq2seq2seq")
class Seq2Seq2SeqPolicy(FlatPolicy):
    model_names = ("controller", "executor")
    trains_on_annotated_only = True

    def first_step(self, goal: str) -> str:
        return join_plan(self.controller.plan(goal, max_len=20))

    def whole_demo_description(self, demo: Demonstration) -> str:
        return join_plan(demo.descriptions)

    def executor_texts(self, demos: Sequence[Demonstration], annotated: frozenset[str]) -> list[str] | None:
        return [join_plan(d.descriptions) for d in demos if d.demo_id in annotated]
