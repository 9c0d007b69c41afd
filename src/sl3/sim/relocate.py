"""Expert interactions replayed from the planner's poses (issue 12 part 3): training observations for pi_E
at the poses it meets when the planner of paper §4 does the navigation.

ALFRED's experts end a navigation leg at their own pose; the planner (`sl3.sim.nav_target`) ends it at an
expert-like pose that is not the same, so pi_E, trained only on the experts' observations, sees at test time
a view it never saw in training before it must act (first failures of the ladder's gold plan / planner /
pi_E row: wrong STOP, interaction refused). Here, for every navigation run of an expert trajectory
followed by interactions:

1. the expert's own actions are replayed up to the start of the navigation run;
2. a copy of that world is taken by the planner to a pose for the run's first interaction (the class of the
   object it acts on, and its receptacle or the class of what holds it now: the ground-truth map and object
   positions, as the planner has at test time; never the trajectory's target poses);
3. the expert's interactions (the maximal run of interaction actions, on the expert's own instances) are
   replayed from there; if every one succeeds, the observations before each of them and after the last are
   kept.

The runs are found from the action types alone (a maximal run of navigation actions, then one of
interactions), not from ALFRED's subgoal indices, so nothing of the gold segmentation is used; the trainer
adds an example wherever one of its segments starts at such a run and ends inside it
(`sl3.train.examples.relocated_examples`).
"""

from __future__ import annotations

import copy
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sl3.alfred.constants import INTERACTION_ACTIONS
from sl3.alfred.language import object_class
from sl3.alfred.records import LowAction, Trajectory
from sl3.sim import observation as ob
from sl3.sim.actions import Act, to_act
from sl3.sim.nav_target import make_target, plan_to_target
from sl3.sim.replay import map_trajectories
from sl3.sim.scene import SceneLibrary
from sl3.sim.world import World


@dataclass
class Relocation:
    """The interactions of `traj` from action `start` on (`n_actions` of them), replayed from the planner's
    pose; `obs` in the observation cache's compact form with n_actions + 1 steps (before each action, after
    the last), so it can be written by `sl3.sim.replay.write_observation_cache` under `task_id`."""

    task_id: str  # "{trajectory task id}@{start}"
    trajectory: str
    start: int
    n_actions: int
    obs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # state, obj_counts, cls, rows


def relocation_id(task_id: str, start: int) -> str:
    return f"{task_id}@{start}"


def interaction_runs(actions: Sequence[LowAction]) -> list[tuple[int, int, int]]:
    """(navigation start, interaction start, interaction end) of every maximal run of navigation actions
    followed by a maximal run of interactions; indices into `actions`, end exclusive."""
    out: list[tuple[int, int, int]] = []
    i, n = 0, len(actions)
    while i < n:
        if actions[i].action in INTERACTION_ACTIONS:
            i += 1
            continue
        nav = i
        while i < n and actions[i].action not in INTERACTION_ACTIONS:
            i += 1
        start = i
        while i < n and actions[i].action in INTERACTION_ACTIONS:
            i += 1
        if i > start:
            out.append((nav, start, i))
    return out


def fork_world(world: World) -> World:
    """A copy of the episode's state that shares the static scene (deep-copying it would cost more than the
    replay itself)."""
    shared = {id(world.scene): world.scene, id(world.traj): world.traj, id(world.kinds): world.kinds,
              id(world.accepts): world.accepts}
    return copy.deepcopy(world, memo=shared)


def _target_of(world: World, a: LowAction):  # noqa: ANN202 - a NavTarget
    """What the planner aims at for expert interaction `a`, at class level, from the current state."""
    cls = object_class(a.object_id) if a.object_id else ""
    if a.action == "PutObject":
        rec = object_class(a.receptacle_id) if a.receptacle_id else None
        held = world.held_object()
        return make_target("PutObject", held.cls if held is not None else cls, rec)
    o = world.resolve(a.object_id) if a.object_id else None
    place = world.objects[o.parent].cls if o is not None and o.parent is not None else None
    return make_target(a.action, cls, place)


def step_all(world: World, acts: Sequence[Act], keep: list | None) -> bool:
    for act in acts:
        if keep is not None:
            keep.append(ob.observe_compact(world))
        ok, _, _, _ = world.apply(act)
        if not ok:
            return False
    return True


def compact_steps(steps: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> tuple[np.ndarray, ...]:
    clss, rows, states = zip(*steps)
    return (np.stack(states).astype(np.float32), np.asarray([len(c) for c in clss], dtype=np.int64),
            np.concatenate(clss).astype(np.int16), np.concatenate(rows).astype(np.float32))


def relocate_trajectory(make_world: Callable[[Trajectory], World], traj: Trajectory,
                        outcomes: Counter[str] | None = None) -> list[Relocation]:
    """Every interaction run of `traj` replayed from the planner's pose (module docstring). `outcomes`
    counts why runs were not kept: "prefix refused" (the expert's own replay failed before the run),
    "no pose" (the planner found no pose for the interaction), "refused" (an action failed on the way or
    at the planner's pose), and "kept"."""
    outcomes = outcomes if outcomes is not None else Counter()
    world = make_world(traj)
    acts = [to_act(a) for a in traj.low_actions]
    out: list[Relocation] = []
    done = 0  # actions of the expert replayed in `world`
    runs = interaction_runs(traj.low_actions)
    for k, (nav, start, end) in enumerate(runs):
        if not step_all(world, acts[done:nav], None):
            outcomes["prefix refused"] += len(runs) - k
            break
        done = nav
        fork = fork_world(world)
        path = plan_to_target(fork, _target_of(fork, traj.low_actions[start]))
        if path is None:
            outcomes["no pose"] += 1
            continue
        steps: list = []
        if not step_all(fork, [Act(p) for p in path], None) or not step_all(fork, acts[start:end], steps):
            outcomes["refused"] += 1
            continue
        steps.append(ob.observe_compact(fork))
        out.append(Relocation(relocation_id(traj.task_id, start), traj.task_id, start, end - start,
                              compact_steps(steps)))
        outcomes["kept"] += 1
    return out




def over_trajectories(trajectories: Sequence[Trajectory], lib: SceneLibrary,
                      per_trajectory: Callable[[Callable[[Trajectory], World], Trajectory, Counter[str]], list[Any]],
                      workers: int, progress: bool, desc: str, object_memory: bool = False
                      ) -> tuple[list[Any], Counter[str]]:
    """per_trajectory(make_world, trajectory, outcomes) for every trajectory (over `workers` forked
    processes, `sl3.sim.replay.map_trajectories`): the results concatenated, the outcomes summed."""

    def one(make: Callable[[Trajectory], World], t: Trajectory) -> list[tuple[list[Any], Counter[str]]]:
        c: Counter[str] = Counter()
        return [(per_trajectory(make, t, c), c)]

    total: Counter[str] = Counter()
    out: list[Any] = []
    for items, c in map_trajectories(trajectories, lib, one, workers, progress, desc=desc,
                                     object_memory=object_memory):
        out.extend(items)
        total.update(c)
    return out, total


def relocate_all(trajectories: Sequence[Trajectory], lib: SceneLibrary, workers: int = 2,
                 progress: bool = True, object_memory: bool = False) -> tuple[list[Relocation], Counter[str]]:
    """`relocate_trajectory` for every trajectory (over `workers` processes), and the outcomes summed."""
    return over_trajectories(trajectories, lib, relocate_trajectory, workers, progress, "planner poses",
                             object_memory)


__all__ = ["Relocation", "compact_steps", "fork_world", "interaction_runs", "over_trajectories", "relocate_all", "relocate_trajectory",
           "relocation_id", "step_all"]
