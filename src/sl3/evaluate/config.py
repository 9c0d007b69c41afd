"""Evaluation configuration: what `evaluate_run` measures, on which episodes, under which limits.

`EvalConfig` is to evaluation what `sl3.train.config.TrainConfig` is to training: one frozen dataclass that
owns every setting and checks it when made, so that `sl3 evaluate` (which builds one from its flags) and a
Python caller get the same one-line errors. The protocols themselves are in `sl3.evaluate.offline`,
`sl3.evaluate.online` and `sl3.evaluate.ladder`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from sl3.errors import UsageError
from sl3.evaluate.agent import DESCRIPTION_SOURCES, MAX_FAILS, MAX_SUBTASK_STEPS

# every section of `sl3 evaluate`, in the order they run
SECTIONS = ("offline", "plan", "segmentation", "online", "end_to_end", "end_to_end_planner", "ladder")
# the sections that roll the agent out in the simulator
ONLINE_SECTIONS = ("online", "end_to_end", "end_to_end_planner", "ladder")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True)
class EvalConfig:
    """Every setting of one evaluation of a trained run.

    split: the split evaluated (any split the data has); data: its data directory (None: `--data`
    resolution, sl3.alfred.paths); limit: N trajectories evenly spaced over the split (None: all);
    sections: which of SECTIONS to compute; all_annotations: every (trajectory, annotation) pair rather
    than one demonstration per trajectory; descriptions: what pi_E executes in the offline and online
    subtask protocols, pi_C's step teacher-forced on the gold plan prefix ("controller", the paper's) or
    the human step ("gold"); grounded: pi_E acts only on what it can point at in view (sl3.sim.grounding;
    False for the ablation); nav_retries: how often a navigation step pi_E stopped where the next step names nothing
    in view is run again (`Agent.nav_retries`; 0: never, the paper's protocol; None: the domain's default,
    `sl3.evaluate.agent.NAV_RETRIES` for ALFRED, 0 where no check exists); compose: free-running plans of a
    goal of several clauses are written clause by clause (`SL3Policy.compose`; False: the goal whole, the paper's
    pi_C; None: the domain's default, on for ALFRED, off elsewhere); max_subtask_steps: pi_E's actions per subtask or plan step; max_fails: ALFRED's
    refused-action limit per episode (None: off); device: where the models run."""

    split: str = "valid_seen"
    data: str | None = None
    limit: int | None = None
    sections: tuple[str, ...] = SECTIONS
    all_annotations: bool = False
    descriptions: str = "controller"
    grounded: bool = True
    nav_retries: int | None = None
    compose: bool | None = None
    max_subtask_steps: int = MAX_SUBTASK_STEPS
    max_fails: int | None = MAX_FAILS
    device: str = "cpu"

    def __post_init__(self) -> None:
        if isinstance(self.sections, str):  # "offline,plan", as the command line writes it
            object.__setattr__(self, "sections", tuple(s.strip() for s in self.sections.split(",") if s.strip()))
        else:
            object.__setattr__(self, "sections", tuple(self.sections))
        self.check()

    def check(self) -> None:
        """Raise UsageError naming the first setting that breaks its rule."""
        if not isinstance(self.split, str) or not self.split.strip():
            raise UsageError(f"evaluation split must be a split name such as 'valid_seen', got {self.split!r}")
        if self.data is not None and (not isinstance(self.data, str) or not self.data.strip()):
            raise UsageError(f"evaluation data must be a data directory or None, got {self.data!r}")
        if self.limit is not None and (not _is_int(self.limit) or self.limit < 1):
            raise UsageError(f"evaluation limit must be an integer >= 1 or None (all), got {self.limit!r}")
        bad = [s for s in self.sections if s not in SECTIONS]
        if bad or not self.sections:
            raise UsageError(f"--sections: unknown {sorted(bad)}; choose from {', '.join(SECTIONS)}" if bad else
                             f"--sections: none given; choose from {', '.join(SECTIONS)}")
        if self.descriptions not in DESCRIPTION_SOURCES:
            raise UsageError(f"--descriptions {self.descriptions!r}: expected one of {', '.join(DESCRIPTION_SOURCES)}")
        if self.nav_retries is not None and (not isinstance(self.nav_retries, int) or isinstance(self.nav_retries, bool)
                                             or self.nav_retries < 0):
            raise UsageError(f"--nav-retries {self.nav_retries!r}: expected an integer >= 0")
        for name in ("all_annotations", "grounded"):
            if not isinstance(getattr(self, name), bool):
                raise UsageError(f"evaluation {name} must be True or False, got {getattr(self, name)!r}")
        if not _is_int(self.max_subtask_steps) or self.max_subtask_steps < 1:
            raise UsageError(f"evaluation max_subtask_steps must be an integer >= 1, got {self.max_subtask_steps!r}")
        if self.max_fails is not None and (not _is_int(self.max_fails) or self.max_fails < 1):
            raise UsageError(f"--max-fails must be an integer >= 1 or None (never), got {self.max_fails!r}")
        from sl3.train.config import check_device

        try:
            check_device(self.device)
        except ValueError as exc:
            raise UsageError(f"--device: {exc}") from None

    def replace(self, **changes: Any) -> EvalConfig:
        """A copy with `changes` (checked again)."""
        return dataclasses.replace(self, **changes)

    @property
    def online(self) -> bool:
        """Whether any section rolls the agent out in the simulator."""
        return any(s in ONLINE_SECTIONS for s in self.sections)
