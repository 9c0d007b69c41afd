"""What every hierarchical policy is (paper §3 and §4 "Baselines"): up to three models and how they act.

A policy owns
- which models it has (`model_names`), how they are sized where policies differ (`executor_limits`),
  and which training algorithm of `sl3.train.run` fits them (`algorithm`);
- how it acts: the description pi_E executes for the next step of a goal (`next_description`), teacher
  forced on a plan prefix or free running on its own previous steps, whether its executor runs the
  whole task in one step (`flat`), and pi_E's state when a subtask starts after an expert prefix
  (`start_executor`; `forces_prefix`);
- how it is saved and loaded (`save`, `load`).
Policies are subclasses registered by name (`sl3.policies.registry`); callers never compare names.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from sl3.interface import ActionLanguage, ActionSpec, Demonstration, Observations
from sl3.errors import UsageError
from sl3.io import atomic_save_dir

MODEL_NAMES = ("controller", "executor", "proposal")


@dataclass(frozen=True)
class ExecutorLimits:
    """Sizes of pi_E that depend on the policy: a flat executor reads a whole plan (or goal) and writes a
    whole demonstration, so its description and step budget are longer."""

    max_description_len: int = 64
    max_steps: int = 100


class Policy:
    """A trained or untrained hierarchical policy: pi_C (controller), pi_E (executor), q (proposal)."""

    name: ClassVar[str]
    model_names: ClassVar[tuple[str, ...]]
    algorithm: ClassVar[str]  # key of sl3.train.run.ALGORITHMS
    flat: ClassVar[bool] = False  # the executor acts out the whole task from one description
    # pi_E continues the whole episode: an expert prefix is forced through its decoder before it acts
    forces_prefix: ClassVar[bool] = False
    segments: ClassVar[bool] = False  # segments demonstrations (has a DP segmentation to evaluate)
    default_fraction: ClassVar[float] = 0.1  # annotated fraction when none is given
    batch_divisor: ClassVar[int] = 1  # whole-demonstration examples are long: smaller batches
    executor_limits: ClassVar[ExecutorLimits] = ExecutorLimits()

    def __init__(self, controller: Any = None, executor: Any = None, proposal: Any = None) -> None:
        self.controller, self.executor, self.proposal = controller, executor, proposal

    # ------------------------------------------------------------------ models

    def models(self) -> list[tuple[str, Any]]:
        return [(n, getattr(self, n)) for n in MODEL_NAMES if getattr(self, n) is not None]

    def executor_texts(self, demos: Sequence[Demonstration], annotated: frozenset[str]) -> list[str] | None:
        """Texts the executor's word vocabulary is built from; None: the annotated step descriptions."""
        return None

    def save(self, run_dir: Path) -> None:
        """Each model to RUN/models/NAME (save_pretrained), swapped in atomically."""
        for name, model in self.models():
            atomic_save_dir(Path(run_dir) / "models" / name, model.save_pretrained)

    @classmethod
    def load(cls, run_dir: Path, language: ActionLanguage, which: Sequence[str] | None = None) -> "Policy":
        """The models saved under RUN/models/ (those present of `which`, default all of the policy's)."""
        from sl3.models.controller import Controller
        from sl3.models.executor import Executor
        from sl3.models.proposal import Proposal

        loaders = {"controller": lambda d: Controller.from_pretrained(d),
                   "executor": lambda d: Executor.from_pretrained(d, language=language),
                   "proposal": lambda d: Proposal.from_pretrained(d, language=language)}
        models = {}
        for name in which or cls.model_names:
            d = Path(run_dir) / "models" / name
            if d.exists():
                models[name] = loaders[name](d)
        return cls(**models)

    def require_trained(self, run_dir: Path) -> None:
        missing = [n for n in self.model_names if n != "proposal" and getattr(self, n) is None]
        if missing:
            raise UsageError(f"--run {run_dir}: the run has not finished training (models missing: "
                             f"{', '.join(missing)})")

    def eval(self) -> "Policy":
        for _, m in self.models():
            m.eval()
        return self

    # ------------------------------------------------------------------ acting

    @property
    def has_controller(self) -> bool:
        return "controller" in self.model_names

    def plans(self, goals: Sequence[str], beam_size: int = 1) -> list[list[str]]:
        """The controller's free-running plan for each goal (greedy; beam search with beam_size > 1)."""
        return self.controller.plans(goals, beam_size=beam_size)

    def describe(self, goal: str, prefix: Sequence[str]) -> str:
        """The description pi_E executes for the step after the plan steps `prefix` (teacher forced: the gold
        steps so far; ALFRED's subgoal evaluation and the offline evaluation)."""
        raise NotImplementedError

    def next_description(self, goal: str, plan: Sequence[str]) -> str | None:
        """Free running (end to end): the next step after the policy's own steps `plan`; None when the plan
        has ended."""
        raise NotImplementedError

    def whole_demo_description(self, demo: Demonstration) -> str:
        """A flat policy's executor input for a whole demonstration (training and evaluation alike)."""
        raise NotImplementedError(f"{self.name} is not a flat policy")

    def gold_description(self, demo: Demonstration, k: int) -> str:
        """pi_E's input for subtask k when the plan is the human one instead of pi_C's (`--descriptions
        gold`): the k-th human step; a flat policy's whole-task text."""
        return self.whole_demo_description(demo) if self.flat else demo.descriptions[k]

    def start_executor(self, description: str, prefix_observations: Observations | None = None,
                       prefix_actions: Sequence[ActionSpec] = ()) -> Any:
        """pi_E's rollout state for a subtask that starts after the expert's `prefix_actions` a_1..a_n (with
        `prefix_observations`, at least n rows, row t the observation before a_t), before its first action.

        (SL)^3's segments are independent (paper eq. 1): pi_E starts fresh on the subtask's own description
        and the prefix is not read. Policies with `forces_prefix` override this."""
        return self.executor.start(description)
