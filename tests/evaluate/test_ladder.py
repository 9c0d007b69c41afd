"""The evaluation ladder (sl3.evaluate.ladder): oracle rungs against the expert's own replay, the learned
rung blind to the episode's gold plan and route, and the first-failure diagnosis on scripted failures."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest

from sl3.evaluate.agent import Agent
from sl3.alfred.language import ActionSpec
from sl3.evaluate.ladder import (Rung, all_rungs, class_in_view, expert_segment_poses, ladder, reached,
                                 rung_results)
from sl3.evaluate.runner import eval_demos
from sl3.policies.sl3 import SL3Policy
from sl3.sim.planner import bfs, successors
from sl3.sim.tasks import subgoal_classes
from sl3.evaluate.tables import ladder_table
from tests.evaluate.test_online import UselessExecutor, _Out


class FixedController:
    """pi_C stand-in that writes the same plan for every goal."""

    def __init__(self, plan: list[str]) -> None:
        self.plan = plan

    def next_descriptions(self, goals: list[str], prefixes: list[list[str]]) -> list[str]:
        return [self.plan[len(p)] if len(p) < len(self.plan) else "" for p in prefixes]


@pytest.fixture(scope="module")
def setting(data_dir: Path) -> tuple[Any, list[Any]]:
    from sl3.sim.env import AlfredEnv

    return AlfredEnv(data_dir, max_steps=1000), eval_demos(data_dir, "valid_seen", 14, False)


def _agent(plan: list[str]) -> Agent:
    return Agent(SL3Policy(controller=FixedController(plan), executor=UselessExecutor()))


def test_twelve_rungs_from_all_oracles_to_all_learned() -> None:
    rungs = all_rungs()
    assert len(set(rungs)) == 12
    assert [r.learned_only for r in rungs].count(True) == 2  # pi_C / {planner, pi_E} / pi_E
    with pytest.raises(ValueError):
        Rung("pi_C", "teleport", "pi_E")


def test_all_oracle_rung_solves_what_the_expert_replay_solves(setting: tuple[Any, list[Any]]) -> None:
    env, demos = setting
    res = rung_results(Rung("gold", "expert", "expert"), _agent([]), env, [d.trajectory for d in demos],
                       [d.goal for d in demos], [d.descriptions for d in demos], progress="")
    assert res["success_rate"]["n"] + res["skipped_goal_at_start"] == len(demos)
    assert res["success_rate"]["rate"] >= 12 / 14  # the expert's own replay: 99.2% of valid_seen
    for ep in res["episodes"]:
        assert (ep["failure"] is None) == ep["success"]


def test_gold_plan_planner_expert_interactions_rung(setting: tuple[Any, list[Any]]) -> None:
    """The planner aimed by the gold plan's text (its next step) instead of the expert's navigation."""
    env, demos = setting
    res = rung_results(Rung("gold", "planner", "expert"), _agent([]), env, [d.trajectory for d in demos],
                       [d.goal for d in demos], [d.descriptions for d in demos], progress="")
    assert res["success_rate"]["rate"] >= 0.75


def test_expert_segment_poses_end_where_the_expert_ends(setting: tuple[Any, list[Any]]) -> None:
    env, demos = setting
    t = demos[0].trajectory
    poses = expert_segment_poses(env, t)
    assert len(poses) == t.num_subgoals and poses[-1] == env.world.pose


def test_learned_rung_reads_nothing_of_the_episode_gold(setting: tuple[Any, list[Any]]) -> None:
    """Acting in a pi_C / planner / pi_E row is the same whatever the episode's gold plan and expert
    actions are: only the diagnosis reads them."""
    env, demos = setting
    agent = _agent(["Go to the counter top.", "Pick up the apple.", "Go to the fridge.", "Put the apple in the fridge."])
    t, other = demos[1].trajectory, demos[8].trajectory
    blind = dataclasses.replace(t, high_pddl=other.high_pddl, low_actions=other.low_actions)
    for rung in (Rung("pi_C", "planner", "pi_E"), Rung("pi_C", "pi_E", "pi_E")):
        a = rung_results(rung, agent, env, [t], [demos[1].goal], progress="")["episodes"][0]
        b = rung_results(rung, agent, env, [blind], [demos[1].goal], progress="")["episodes"][0]
        for key in ("success", "steps", "failed_actions", "plan"):
            assert a[key] == b[key], key


def test_first_failure_names_the_component(setting: tuple[Any, list[Any]]) -> None:
    env, demos = setting
    d = demos[0]
    # gold plan, expert navigation, an executor that only tries an impossible put: the interaction fails
    res = rung_results(Rung("gold", "expert", "pi_E"), _agent([]), env, [d.trajectory], [d.goal],
                       [d.descriptions], progress="")
    f = res["episodes"][0]["failure"]
    assert f["reason"] == "interaction: refused" and "PutObject" in f["detail"]
    assert res["failure_reasons"] == {"interaction: refused": 1}
    # a controller that asks for an object the task never touches
    first = next(s for s in d.trajectory.subgoals if s.action != "GotoLocation")
    wrong = "Pick up the baseball bat." if "baseballbat" not in first.args else "Pick up the apple."
    res = rung_results(Rung("pi_C", "planner", "expert"), _agent([wrong]), env, [d.trajectory], [d.goal],
                       progress="")
    assert res["episodes"][0]["failure"]["reason"] == "controller: wrong skill/object"
    # a controller that stops at once
    res = rung_results(Rung("pi_C", "expert", "expert"), _agent([]), env, [d.trajectory], [d.goal], progress="")
    assert res["episodes"][0]["failure"]["reason"] == "controller: ended the plan early"


class TurningExecutor:
    """pi_E stand-in for a navigation step: STOP at once (turns=0), or turn left `turns` times and STOP."""

    def __init__(self, turns: int) -> None:
        self.turns = turns

    def start(self, description: str) -> int:
        return self.turns

    def step(self, state: int, *obs: Any, **_: Any) -> tuple[_Out, int]:
        if state == 0:
            return _Out(None, True), 0
        return _Out(ActionSpec("RotateLeft"), False), state - 1


def test_a_navigation_miss_says_how_pi_e_ended(setting: tuple[Any, list[Any]]) -> None:
    """Gold plan, pi_E navigation, expert interactions, on an episode whose first target is not in view at the
    start: a pi_E that stops at once misses by STOP, never saw the target, and stands as far from the
    expert's pose as the start does; one that would turn round twice on a budget of 4 actions (one full turn)
    misses by the step limit, has seen the target on the way exactly when a turn on the spot shows it, and
    ends where it started."""
    env, demos = setting

    def target_in_view_at_start(d: Any) -> bool:
        env.reset(options={"trajectory": d.trajectory})
        return reached(env.world, d.trajectory.subgoals, 0)

    d = next(d for d in demos if d.trajectory.subgoals[0].action == "GotoLocation" and not target_in_view_at_start(d))
    poses = expert_segment_poses(env, d.trajectory)
    env.reset(options={"trajectory": d.trajectory})
    path = bfs(env.world.pose, lambda p: successors(p, env.world.scene.navigable), lambda p: p == poses[0])
    assert path
    place = class_in_view(env.world, subgoal_classes(d.trajectory.subgoals[0])[0])  # both end in the start's view
    in_view = []
    for _ in range(4):
        env.step(ActionSpec("RotateLeft"))
        in_view.append(reached(env.world, d.trajectory.subgoals, 0))
    for turns, ended, passed in ((0, "STOP", False), (8, "step limit", any(in_view))):
        agent = Agent(SL3Policy(controller=FixedController([]), executor=TurningExecutor(turns)))
        res = rung_results(Rung("gold", "pi_E", "expert"), agent, env, [d.trajectory], [d.goal], [d.descriptions],
                           max_subtask_steps=4, progress="")
        f = res["episodes"][0]["failure"]
        assert f["reason"] == "navigation: did not reach" and f["step"] == 0
        assert f["navigation"] == {"ended": ended, "actions": min(turns, 4), "passed_target": passed,
                                   "to_expert_pose": len(path), "place_in_view": place}
        assert res["navigation_misses"] == {"n": 1, "ended": {ended: 1}, "passed_target": {ended: int(passed)},
                                            "place_in_view": int(place), "actions_median": min(turns, 4),
                                            "to_expert_pose_median": len(path)}
        line = ladder_table({"rows": [{"controller": "gold", "navigation": "pi_E", "interactions": "expert", **res}]})
        assert f"of 1 \"did not reach\", pi_E ended by {ended} 1 ({int(passed)} had the target" in line
    assert any(in_view), "the episode chosen shows no turn on the spot its target: the passed_target case is untested"


def test_ladder_runs_every_rung_on_the_same_episodes(setting: tuple[Any, list[Any]]) -> None:
    env, demos = setting
    rungs = [Rung("gold", "expert", "expert"), Rung("pi_C", "pi_E", "pi_E")]
    out = ladder(_agent([]), env, demos[:3], rungs)
    assert [(r["controller"], r["navigation"], r["interactions"]) for r in out["rows"]] == [
        ("gold", "expert", "expert"), ("pi_C", "pi_E", "pi_E")]
    assert len({r["success_rate"]["n"] + r["skipped_goal_at_start"] for r in out["rows"]}) == 1


def test_the_ladder_replays_each_expert_once_for_all_its_rungs(setting: tuple[Any, list[Any]],
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """The expert's segment poses (expert navigation's targets, a pi_E miss's distance) are the same for every
    rung: one replay per episode, and each rung's episodes as with a replay of its own."""
    import sl3.evaluate.ladder as lad

    env, demos = setting
    rungs = [Rung("gold", "expert", "expert"), Rung("gold", "pi_E", "expert"), Rung("pi_C", "pi_E", "pi_E")]
    calls: list[str] = []
    real = lad.expert_segment_poses
    monkeypatch.setattr(lad, "expert_segment_poses", lambda e, t: calls.append(t.task_id) or real(e, t))
    out = ladder(_agent(["Go to the sink"]), env, demos[:3], rungs)
    assert sorted(calls) == sorted({d.trajectory.task_id for d in demos[:3]})
    for rung, row in zip(rungs, out["rows"]):
        alone = rung_results(rung, _agent(["Go to the sink"]), env, [d.trajectory for d in demos[:3]],
                             [d.goal for d in demos[:3]], [d.descriptions for d in demos[:3]], progress="")
        assert row["episodes"] == alone["episodes"]


def test_ladder_table_and_figure(setting: tuple[Any, list[Any]]) -> None:
    from sl3.evaluate.ladder_plot import ladder_figure
    from sl3.evaluate.tables import ladder_table

    env, demos = setting
    rungs = [Rung("gold", "expert", "expert"), Rung("gold", "expert", "pi_E"), Rung("pi_C", "pi_E", "pi_E")]
    out = ladder(_agent([]), env, demos[:3], rungs)
    table = ladder_table(out)
    assert table.count("\n") == 1 + len(rungs) and "interaction: refused" in table
    fig = ladder_figure(out)
    assert fig is not None and len(fig.axes) == 2
    assert [t.get_text() for t in fig.axes[0].get_yticklabels()][0].startswith("gold plan · expert nav")
    assert ladder_figure({"note": "flat"}) is None and ladder_table({"note": "flat"}) == "flat"
