"""Expert interactions replayed from the planner's poses: the runs are found from the action types alone,
each kept run's interactions are legal from the pose the planner reached, that pose is the planner's (not
the expert's), and forking the world leaves the expert's own replay untouched."""

from __future__ import annotations

from collections import Counter

import numpy as np

from sl3.alfred.records import LowAction
from sl3.sim import observation as ob
from sl3.sim.actions import Act
from sl3.sim.relocate import fork_world, interaction_runs, relocate_trajectory
from sl3.sim.replay import replay_trajectory
from tests.sim.test_sim_support import train_head, world


def _acts(names: str) -> list[LowAction]:
    full = {"M": "MoveAhead", "L": "LookDown", "R": "RotateLeft", "P": "PickupObject", "T": "PutObject",
            "O": "OpenObject"}
    return [LowAction(action=full[c], object_id=None, receptacle_id=None, high_idx=0) for c in names]


def test_runs_are_navigation_then_interactions_by_action_type() -> None:
    assert interaction_runs(_acts("MMLP")) == [(0, 3, 4)]
    assert interaction_runs(_acts("PMMOTM")) == [(1, 3, 5)]  # a leading interaction has no navigation run
    assert interaction_runs(_acts("MRPMMLTO")) == [(0, 2, 3), (3, 6, 8)]
    assert interaction_runs(_acts("MMM")) == []  # navigation that ends the trajectory replaces nothing
    assert interaction_runs([]) == []


def test_a_fork_is_independent_of_its_world() -> None:
    t = train_head()[0]
    w = world(t)
    f = fork_world(w)
    assert f.scene is w.scene
    first = next(a for a in t.low_actions if a.action == "MoveAhead")
    before = w.pose
    f.apply(Act(first.action))
    assert w.pose == before
    assert all(np.array_equal(a.pos, b.pos) for a, b in zip(w.objects, f.objects))


def test_kept_runs_start_at_the_planners_pose_and_their_interactions_succeed() -> None:
    outcomes: Counter[str] = Counter()
    relocs = []
    trajs = train_head()[:12]
    for t in trajs:
        relocs += relocate_trajectory(world, t, outcomes)
    runs = sum(len(interaction_runs(t.low_actions)) for t in trajs)
    assert sum(outcomes.values()) == runs
    assert outcomes["kept"] == len(relocs) >= 0.8 * runs, outcomes
    by_id = {t.task_id: t for t in trajs}
    moved = 0
    for r in relocs:
        t = by_id[r.trajectory]
        state, counts, cls, rows = r.obs
        assert len(state) == len(counts) == r.n_actions + 1
        assert counts.sum() == len(cls) == len(rows)
        assert r.task_id == f"{t.task_id}@{r.start}"
        assert all(a.action not in ("MoveAhead", "RotateLeft", "RotateRight", "LookUp", "LookDown")
                   for a in t.low_actions[r.start:r.start + r.n_actions])
        # the expert's own observation before the same action, from its replay
        expert = replay_trajectory(world(t), t, keep_obs=True).obs
        assert expert is not None
        moved += not np.array_equal(expert[0][r.start], state[0])
    assert moved >= 0.5 * len(relocs), (moved, len(relocs))  # the views are the planner's, not copies
    assert ob.COMPACT_STATE == relocs[0].obs[0].shape[1]
