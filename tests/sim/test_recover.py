"""Navigation recoveries: every kept recovery is navigation that ends exactly where the expert's navigation
run ended (its last observation is the expert's own there, from an independent replay), it starts somewhere
else, and the draws are the same on every call."""

from __future__ import annotations

from collections import Counter

import numpy as np

from sl3.alfred.constants import NAVIGATION_ACTIONS
from sl3.sim.recover import recover_all, recover_trajectory, recovery_id
from sl3.sim.relocate import interaction_runs
from sl3.sim.replay import replay_trajectory
from tests.sim.test_sim_support import library, train_head, world


def _rows(obs: tuple[np.ndarray, ...], t: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State, classes and object rows of step t of a compact observation tuple."""
    state, counts, cls, rows = obs
    a = int(counts[:t].sum())
    return state[t], cls[a:a + counts[t]], rows[a:a + counts[t]]


def test_recoveries_end_at_the_experts_pose_after_the_run_and_start_elsewhere() -> None:
    trajs = train_head()[:10]
    outcomes: Counter[str] = Counter()
    moved = kept = 0
    for t in trajs:
        recs = recover_trajectory(world, t, per_run=2, outcomes=outcomes)
        expert = replay_trajectory(world(t), t, keep_obs=True).obs
        assert expert is not None
        ex = (expert[0], expert[1], expert[2], expert[3])
        runs = {(nav, start) for nav, start, _ in interaction_runs(t.low_actions) if start > nav}
        for r in recs:
            kept += 1
            assert (r.start, r.end) in runs and r.trajectory == t.task_id
            assert r.task_id.startswith(recovery_id(t.task_id, r.start, r.end, 0)[:-1])
            assert r.actions and all(a in NAVIGATION_ACTIONS for a in r.actions)
            assert len(r.obs[0]) == len(r.actions) + 1
            for got, want in zip(_rows(r.obs, len(r.actions)), _rows(ex, r.end)):
                np.testing.assert_array_equal(got, want)  # the expert's own view after its run
            moved += not all(np.array_equal(g, w) for g, w in zip(_rows(r.obs, 0), _rows(ex, r.start)))
    assert sum(outcomes.values()) >= kept >= 0.8 * sum(outcomes.values()), outcomes
    assert moved == kept  # a recovery never starts at the expert's pose at the start of its run


def test_the_draws_are_seeded() -> None:
    t = train_head()[3]
    a = recover_trajectory(world, t, per_run=2)
    b = recover_trajectory(world, t, per_run=2)
    assert [(r.task_id, r.actions) for r in a] == [(r.task_id, r.actions) for r in b]
    for r, s in zip(a, b):
        np.testing.assert_array_equal(r.obs[0], s.obs[0])
    assert len({r.task_id for r in a}) == len(a)


def test_recover_all_sums_the_outcomes_of_every_trajectory() -> None:
    trajs = list(train_head()[:3])
    recs, outcomes = recover_all(trajs, library(), per_run=1, workers=1, progress=False)
    runs = sum(1 for t in trajs for nav, start, _ in interaction_runs(t.low_actions) if start > nav)
    assert sum(outcomes.values()) == runs and outcomes["kept"] == len(recs)
    assert [r.task_id for r in recs] == [r.task_id for t in trajs for r in recover_trajectory(world, t, per_run=1)]


def test_the_expert_style_planner_walks_as_the_experts_do() -> None:
    from sl3.sim.actions import to_act
    from sl3.sim.recover import expert_style_path
    from sl3.sim.relocate import fork_world, step_all

    same = first = runs = 0
    for t in train_head()[:20]:
        w = world(t)
        acts = [to_act(a) for a in t.low_actions]
        done = 0
        for nav, start, _ in interaction_runs(t.low_actions):
            if start <= nav:
                continue
            assert step_all(w, acts[done:nav], None)
            done = nav
            g = fork_world(w)
            assert step_all(g, acts[nav:start], None)
            path = expert_style_path(w, g.pose)
            expert = [a.action for a in t.low_actions[nav:start]]
            assert path is not None and len(path) <= len(expert)  # a shortest way, in the experts' manner
            runs += 1
            same += path == expert
            first += path[:1] == expert[:1]
    assert same >= 0.4 * runs and first >= 0.9 * runs, (same, first, runs)
