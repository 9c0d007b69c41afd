"""The rung "gold plan + planner + expert interactions" on real valid_seen episodes, and the
planner as the (SL)^3+planner agent calls it through the online protocols."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from sl3.evaluate.agent import Agent
from sl3.evaluate.oracles import ExpertInteractions, GoldController
from sl3.evaluate.gold_rollout import gold_rung, next_target
from sl3.evaluate.online import end_to_end
from sl3.evaluate.runner import eval_demos
from sl3.policies.sl3 import SL3Policy

# evenly spaced over valid_seen (grouped by task type, so all 7 are in), all of it where it has fewer (the
# fixture's 22); all 251 of the full split: docs/evaluation.md
N_EPISODES = 60


@pytest.fixture(scope="module")
def library(data_dir: Path) -> Any:
    from sl3.sim.scene import SceneLibrary

    return SceneLibrary(data_dir)


@pytest.fixture(scope="module")
def episodes(data_dir: Path) -> list[Any]:
    from sl3.alfred.data import load_split

    trajs = load_split(data_dir, "valid_seen").trajectories
    n = min(N_EPISODES, len(trajs))
    return [trajs[round(i * len(trajs) / n)] for i in range(n)]


def test_gold_plan_with_the_planner_succeeds_on_most_episodes(episodes: list[Any], library: Any) -> None:
    """>= 75% with the target-pose planner; the old planner (first pose seeing the class) measured by the same
    code in the same run stays far below (it stops at the 1.5 m edge with the wrong tilt)."""
    from sl3.sim.world import World

    res = gold_rung(episodes, lambda t: World(library.for_trajectory(t), t, library.constants))
    new, old = res["target"]["success_rate"], res["visible"]["success_rate"]
    assert new["n"] == old["n"] == len(episodes) >= 20
    assert new["rate"] >= 0.75
    assert old["rate"] < new["rate"] - 0.3
    assert len(res["target"]["by_task_type"]) == 7


def test_the_planner_target_uses_classes_of_the_next_subgoal(episodes: list[Any]) -> None:
    t = next(t for t in episodes if t.task_type == "pick_cool_then_place_in_recep")
    k = next(k for k, sg in enumerate(t.subgoals) if sg.action == "GotoLocation" and t.subgoals[k + 1].action == "CoolObject")
    target = next_target(t.subgoals, k)
    assert target is not None and target.kind == "CoolObject" and target.acted_class == "Fridge"
    assert "|" not in target.object_class  # a class, never an instance id


def test_end_to_end_planner_agent_with_gold_steps_solves_most_episodes(data_dir: Path) -> None:
    """(SL)^3+planner through `end_to_end` (the planner aimed at the controller's next step, asked for
    before navigating) with gold step texts and the expert's class-level interactions."""
    from sl3.sim.env import AlfredEnv

    env = AlfredEnv(data_dir, max_steps=1000)
    demos = eval_demos(data_dir, "valid_seen", 14, False)
    solved = n = 0
    for d in demos:
        agent = Agent(SL3Policy(controller=GoldController(d.descriptions), executor=ExpertInteractions(d)),
                      use_planner=True)
        e2e = end_to_end(agent, env, [d.trajectory], [d.goal])
        if e2e["skipped_goal_at_start"]:
            continue
        n += 1
        ep = e2e["episodes"][0]
        solved += ep["success"]
        assert ep["plan"] == list(d.descriptions[: len(ep["plan"])])  # the peeked step is executed, once
    assert n >= 12 and solved >= 0.75 * n, (solved, n)
