"""(SL)^3's policy (paper §3): pi_C writes the plan one description at a time, pi_E executes each until
STOP, q names the segments of unannotated demonstrations during training (Algorithm 1).

Free running, a goal of several clauses is planned clause by clause (`Controller.composed_plans`,
docs/models.md, "Goals of several clauses") unless `compose` is off; the teacher-forced protocols (`describe`: pi_C on the gold plan so far)
read the goal whole, as the paper's pi_C does."""

from __future__ import annotations

from collections.abc import Sequence

from sl3.policies.base import MODEL_NAMES, Policy
from sl3.policies.registry import register_policy


@register_policy("sl3")
class SL3Policy(Policy):
    model_names = MODEL_NAMES
    algorithm = "sl3"
    segments = True
    compose = True  # plan a goal of several clauses one clause at a time (False: the paper's pi_C, whole goals)

    def plans(self, goals: Sequence[str], beam_size: int = 1) -> list[list[str]]:
        if not self.compose or not hasattr(self.controller, "composed_plans"):  # an oracle controller of the tests
            return super().plans(goals, beam_size)
        return self.controller.composed_plans(goals, beam_size=beam_size)

    def composes(self, goal: str) -> bool:
        """Whether `goal`'s free-running plan is written clause by clause (`Controller.composes`, `compose` on)."""
        return self.compose and hasattr(self.controller, "composes") and self.controller.composes(goal)

    def describe(self, goal: str, prefix: Sequence[str]) -> str:
        return self.controller.next_descriptions([goal], [list(prefix)])[0]

    def next_description(self, goal: str, plan: Sequence[str]) -> str | None:
        if self.composes(goal):
            # greedy decoding does not read the world, so the composed plan is written once per goal and
            # handed out a step at a time; a plan of other steps (the online protocol's gold prefix) goes on whole
            composed = self._composed(goal)
            if list(plan) == composed[: len(plan)]:
                return composed[len(plan)] if len(plan) < len(composed) else None
        desc = self.describe(goal, plan)
        return desc if desc.strip() else None  # pi_C ends the plan with an empty step

    def _composed(self, goal: str) -> list[str]:
        cache: dict[str, list[str]] = self.__dict__.setdefault("_composed_plans", {})
        if goal not in cache:
            if len(cache) >= 64:  # an agent acts on one goal at a time: keep the latest few
                cache.clear()
            cache[goal] = self.plans([goal])[0]
        return cache[goal]
