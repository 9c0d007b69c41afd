"""Controller pi_C(tau_i | tau_<i, g): goal -> subtask descriptions one at a time (paper eq. 1, section 4).

Each step is a text-to-text problem: the source holds the goal and the descriptions emitted so far, the
target is the next description; the end-of-plan marker is the empty description (the decoder emits EOS
at once). A plan of m descriptions gives m + 1 training examples.
"""

from __future__ import annotations

from collections.abc import Sequence

from torch import Tensor

from sl3.models.config import ControllerConfig
from sl3.models.seq2seq import Seq2SeqModel

END_OF_PLAN = ""


def controller_source(goal: str, previous: Sequence[str]) -> str:
    done = " | ".join(previous) if previous else "nothing"
    return f"goal: {goal} done: {done}"


def controller_examples(goal: str, plan: Sequence[str]) -> list[tuple[str, str]]:
    """(source, target) for every step of a plan, the last target being END_OF_PLAN."""
    steps = list(plan) + [END_OF_PLAN]
    return [(controller_source(goal, plan[:i]), t) for i, t in enumerate(steps)]


class Controller(Seq2SeqModel):
    config_class = ControllerConfig
    config: ControllerConfig

    @classmethod
    def template_texts(cls) -> list[str]:
        return [controller_source("", ["", ""])]

    def _flatten(
        self, goals: Sequence[str], plans: Sequence[Sequence[str]]
    ) -> tuple[list[str], list[str], list[int]]:
        if len(goals) != len(plans):
            raise ValueError(f"{len(goals)} goals but {len(plans)} plans")
        src, tgt, owner = [], [], []
        for b, (g, p) in enumerate(zip(goals, plans, strict=True)):
            for s, t in controller_examples(g, p):
                src.append(s)
                tgt.append(t)
                owner.append(b)
        return src, tgt, owner

    def loss(self, goals: Sequence[str], plans: Sequence[Sequence[str]]) -> Tensor:
        """Mean token NLL over all steps (end-of-plan included) of the given plans."""
        src, tgt, _ = self._flatten(goals, plans)
        return self.text_loss(src, tgt)

    def log_likelihood(self, goals: Sequence[str], plans: Sequence[Sequence[str]]) -> Tensor:
        """log pi_C(plan, end | goal) = sum_i log pi_C(tau_i | tau_<i, g) + log pi_C(end | tau, g) -> (B,)."""
        src, tgt, owner = self._flatten(goals, plans)
        per_step = self.text_log_likelihood(src, tgt)
        out = per_step.new_zeros(len(goals))
        return out.index_add(0, per_step.new_tensor(owner).long(), per_step)

    def next_descriptions(
        self, goals: Sequence[str], previous: Sequence[Sequence[str]], beam_size: int = 1
    ) -> list[str]:
        """The next description for each (goal, descriptions so far); END_OF_PLAN ('') ends the plan."""
        return self.generate(
            [controller_source(g, p) for g, p in zip(goals, previous, strict=True)], beam_size
        )

    def plans(self, goals: Sequence[str], beam_size: int = 1, max_len: int | None = None) -> list[list[str]]:
        """Step-by-step argmax plans (each step greedy or beam), batched over goals."""
        max_len = max_len or self.config.max_plan_len
        plans: list[list[str]] = [[] for _ in goals]
        live = list(range(len(goals)))
        for _ in range(max_len):
            if not live:
                break
            nxt = self.next_descriptions([goals[i] for i in live], [plans[i] for i in live], beam_size)
            still = []
            for i, d in zip(live, nxt, strict=True):
                if d.strip() == END_OF_PLAN:
                    continue
                plans[i].append(d)
                still.append(i)
            live = still
        return plans

    def plan(self, goal: str, beam_size: int = 1, max_len: int | None = None) -> list[str]:
        return self.plans([goal], beam_size, max_len)[0]
