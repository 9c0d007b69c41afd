"""(SL)^3's policy (paper §3): pi_C writes the plan one description at a time, pi_E executes each until
STOP, q names the segments of unannotated demonstrations during training (Algorithm 1)."""

from __future__ import annotations

from collections.abc import Sequence

from sl3.policies.base import MODEL_NAMES, Policy
from sl3.policies.registry import register_policy


@register_policy("sl3")
class SL3Policy(Policy):
    model_names = MODEL_NAMES
    algorithm = "sl3"
    segments = True

    def describe(self, goal: str, prefix: Sequence[str]) -> str:
        return self.controller.next_descriptions([goal], [list(prefix)])[0]

    def next_description(self, goal: str, plan: Sequence[str]) -> str | None:
        desc = self.describe(goal, plan)
        return desc if desc.strip() else None  # pi_C ends the plan with an empty step
