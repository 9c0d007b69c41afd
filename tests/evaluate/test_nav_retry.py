"""Re-planning after a failed navigation step (`Agent.nav_retries`, `sl3 evaluate --nav-retries`): a navigation
step pi_E stopped where nothing the plan's next step names is in view is run again, at most N times, and never
where the next step can start."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from sl3.alfred.data import load_split
from sl3.evaluate.agent import Agent, next_step_possible
from sl3.sim.env import AlfredEnv
from sl3.sim.observation import NUM_CLASSES, OBJECT_CLASSES


def _first_obs(data_dir: Path) -> dict[str, Any]:
    env = AlfredEnv(data_dir)
    obs, _ = env.reset(options={"trajectory": load_split(data_dir, "valid_seen").trajectories[0]})
    return obs


def _classes_in_reach(obs: dict[str, Any]) -> set[str]:
    from sl3.sim.grounding import _FAR

    f, m = np.asarray(obs["obs_feats"]), np.asarray(obs["obs_mask"], dtype=bool)
    return {OBJECT_CLASSES[int(r[:NUM_CLASSES].argmax())] for r in f[m] if r[_FAR] < 0.5}


def _closed_container_holding(obs: dict[str, Any]) -> bool:
    from sl3.sim.grounding import _FAR, _FLAG
    from sl3.sim.observation import CONTENTS_COLUMN

    f, m = np.asarray(obs["obs_feats"]), np.asarray(obs["obs_mask"], dtype=bool)
    rows = f[m]
    rows = rows[rows[:, _FAR] < 0.5]
    return bool(((rows[:, _FLAG["openable"]] > 0.5) & (rows[:, _FLAG["open"]] < 0.5) & (rows[:, CONTENTS_COLUMN] > 0)).any())


def test_the_next_step_is_possible_only_with_what_it_names_in_view(data_dir: Path) -> None:
    obs = _first_obs(data_dir)
    near = _classes_in_reach(obs)
    assert near, "the fixture's first view shows something within reach"
    seen = sorted(near)[0]
    absent = next(c for c in ("Potato", "Egg", "Kettle", "Plunger") if c not in near)
    assert next_step_possible(obs, f"pick up the {seen.lower()}")
    # an object out of view: possible only where a closed container in reach holds something (it may be inside)
    assert next_step_possible(obs, f"pick up the {absent.lower()}") == _closed_container_holding(obs)
    assert next_step_possible(obs, None) and next_step_possible(obs, "go to the fridge")


class _Policy:
    """Two steps, pi_E stopping at once every time: the agent's retries are counted by its starts."""

    flat = False
    name = "spy"

    def __init__(self, plan: list[str]) -> None:
        self.plan, self.asked = plan, 0
        self.starts: list[str] = []
        policy = self

        class _Executor:
            def start(self, desc: str) -> str:
                policy.starts.append(desc)
                return desc

            def step(self, state: str, *obs: Any, **kw: Any) -> tuple[Any, str]:
                return SimpleNamespace(stop=True, action=None), state

        self.executor, self.controller, self.proposal = _Executor(), None, None

    def next_description(self, goal: str, steps: list[str]) -> str | None:
        self.asked += 1
        return self.plan[len(steps)] if len(steps) < len(self.plan) else None


@pytest.mark.parametrize("retries", [0, 1, 3])
def test_act_runs_a_navigation_step_again_at_most_n_times_when_the_next_cannot_start(data_dir: Path,
                                                                                    retries: int) -> None:
    obs = _first_obs(data_dir)
    absent = next(c for c in ("Plunger", "Kettle", "Egg") if c not in _classes_in_reach(obs))
    policy = _Policy(["go to the counter", f"pick up the {absent.lower()}"])
    agent = Agent(policy, nav_retries=retries)  # type: ignore[arg-type]
    agent.reset("a goal")
    assert not _closed_container_holding(obs), "the fixture's first view: no closed container within reach"
    assert agent.act(obs) is None  # pi_E stops every step: the plan runs out
    assert policy.starts == ["go to the counter"] * (1 + retries) + [policy.plan[1]]
    assert agent.steps == policy.plan


def test_act_does_not_run_a_step_again_when_the_next_can_start(data_dir: Path) -> None:
    obs = _first_obs(data_dir)
    seen = sorted(_classes_in_reach(obs))[0]
    policy = _Policy(["go to the counter", f"pick up the {seen.lower()}"])
    agent = Agent(policy, nav_retries=3)  # type: ignore[arg-type]
    agent.reset("a goal")
    assert agent.act(obs) is None
    assert policy.starts == policy.plan  # no retry
    interaction = _Policy(["pick up the apple", "pick up the apple"])
    agent = Agent(interaction, nav_retries=3)  # type: ignore[arg-type]
    agent.reset("a goal")
    agent.act(obs)
    assert interaction.starts == interaction.plan  # only navigation steps are run again


def test_nav_retries_must_be_a_count() -> None:
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="nav_retries"):
            Agent(_Policy([]), nav_retries=bad)  # type: ignore[arg-type]
