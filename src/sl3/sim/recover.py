"""Navigation from states off the expert's path (issue 12 part 3, for pi_E's "Go to" steps): the planner's
way back to the pose where the expert ended the navigation run.

pi_E learns navigation by imitation from the expert's states only, so one step off the expert's path it is
somewhere it never trained and its errors compound: on its own run's dev demos, pi_E's failed "Go to"
rollouts end with STOP after about as many steps as the expert took, having come closer (median best 6
actions from the target pose) and then gone away again (median end 14, start 13;
benchmarks/goto_failures.py). The cure of imitation learning for that (noise injection, as in DART: the
states a slightly wrong policy visits, labelled by the expert) needs an expert that can act from any state,
and the shortest-path planner over the ground-truth map is one. For every navigation run of a train
trajectory that leads to an interaction (`sl3.sim.relocate.interaction_runs`):

1. the expert's own actions are replayed up to the start of the run;
2. for each of `per_run` seeded draws, a copy of that world follows the expert part of the way (a random
   number of the run's actions), then takes 1 to `max_noise` random navigation actions (refused ones
   are retried with another);
3. a breadth-first planner (`sl3.sim.planner`, in the experts' manner: `expert_style_path`) finds the
   shortest navigation from there to the expert's own pose at the end of the run (position, heading and
   camera horizon); its actions and the observations before each of them and after the last are kept.

Train trajectories only: the target pose is the expert's, which is what imitation learns from and what an
evaluated episode never gives away. The trainer adds an example wherever a labelled segment is exactly the
navigation run (`sl3.train.examples.recovery_examples`): the segment's description, the planner's actions.
"""

from __future__ import annotations

import operator
import random
import zlib
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np

from sl3.alfred.constants import HORIZON_STEP, NAVIGATION_ACTIONS
from sl3.alfred.records import Trajectory
from sl3.sim import observation as ob
from sl3.sim.actions import Act, to_act
from sl3.sim.geometry import AgentPose
from sl3.sim.planner import bfs, successors
from sl3.sim.relocate import compact_steps, fork_world, interaction_runs, over_trajectories, step_all
from sl3.sim.scene import SceneLibrary
from sl3.sim.world import World


@dataclass
class Recovery:
    """From a state near the expert's between actions `start` and `end` (end exclusive: the navigation run)
    of `trajectory`, the planner's `actions` reach the expert's pose after action end - 1; `obs` in the
    observation cache's compact form, len(actions) + 1 rows (before each action, after the last)."""

    task_id: str  # "{trajectory task id}@{start}-{end}#{draw}"
    trajectory: str
    start: int
    end: int
    actions: tuple[str, ...]
    obs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # state, obj_counts, cls, rows


def recovery_id(task_id: str, start: int, end: int, draw: int) -> str:
    return f"{task_id}@{start}-{end}#{draw}"


def _perturb(world: World, rng: random.Random, n: int) -> int:
    """Apply `n` random navigation actions the world accepts (at most 3n tries); how many were applied."""
    done = 0
    for _ in range(3 * n):
        if done == n:
            break
        ok, _, _, _ = world.apply(Act(rng.choice(NAVIGATION_ACTIONS)))
        done += bool(ok)
    return done


NAV_HORIZON = 45  # ALFRED's experts walk with the camera at 45 degrees (see expert_style_path)
WALK = ("MoveAhead", "RotateLeft", "RotateRight")


def expert_style_path(world: World, goal: AgentPose) -> list[str] | None:
    """A shortest way to `goal` in the manner of ALFRED's expert navigation: tilt the camera to NAV_HORIZON
    first, walk and turn there (breadth-first over position and heading: MoveAhead before turns on ties),
    tilt to the goal's horizon last. None if the goal cannot be reached.

    Why not the plain BFS over all five actions: its paths interleave the tilts anywhere, while the
    experts' runs start with a LookDown or LookUp to 45 and end with the tilt to the target horizon
    (train's first 40 trajectories, 77 navigation runs, from the expert's own start: the plain BFS gives
    10 of them exactly, this one 42, with the expert's first action in 74, and both are never longer than
    the expert's). Recoveries labelled in another manner than the demonstrations teach pi_E two answers
    for the same state (measured: trained on the plain BFS's recoveries, the quick run's dev GoTo fell)."""
    def tilts(h0: int, h1: int) -> list[str]:
        n = (h1 - h0) // HORIZON_STEP
        return ["LookDown"] * n if n > 0 else ["LookUp"] * -n

    nav_map = world.scene.navigable
    here = world.pose
    start = AgentPose(here.ix, here.iz, here.rotation, NAV_HORIZON)
    end = AgentPose(goal.ix, goal.iz, goal.rotation, NAV_HORIZON)
    walk = bfs(start, lambda q: ((a, r) for a, r in successors(q, nav_map) if a in WALK),  # type: ignore[arg-type]
               partial(operator.eq, end))
    if walk is None:
        return None
    return tilts(here.horizon, NAV_HORIZON) + walk + tilts(NAV_HORIZON, goal.horizon)


def recover_trajectory(make_world: Callable[[Trajectory], World], traj: Trajectory, per_run: int = 2,
                       max_noise: int = 4, outcomes: Counter[str] | None = None) -> list[Recovery]:
    """The recoveries of every navigation run of `traj` (module docstring), seeded by the trajectory and
    the run, so the same call gives the same draws. `outcomes` counts each draw: "kept", "at the pose" (the
    noise led back to the expert's pose: nothing to recover), "no path", "refused" (the planner's path was
    refused on the way: the map and the world disagree), and per run "prefix refused" (the expert's own
    replay failed before it)."""
    outcomes = outcomes if outcomes is not None else Counter()
    world = make_world(traj)
    acts = [to_act(a) for a in traj.low_actions]
    out: list[Recovery] = []
    done = 0
    runs = [(nav, start) for nav, start, _ in interaction_runs(traj.low_actions) if start > nav]
    for k, (nav, start) in enumerate(runs):
        if not step_all(world, acts[done:nav], None):
            outcomes["prefix refused"] += len(runs) - k
            break
        done = nav
        goal_world = fork_world(world)
        if not step_all(goal_world, acts[nav:start], None):
            outcomes["prefix refused"] += len(runs) - k
            break
        goal = goal_world.pose
        for draw in range(per_run):
            key = recovery_id(traj.task_id, nav, start, draw)
            rng = random.Random(zlib.crc32(key.encode()))
            fork = fork_world(world)
            step_all(fork, acts[nav:rng.randrange(nav, start)], None)  # the expert's own: accepted
            _perturb(fork, rng, rng.randint(1, max_noise))
            path = expert_style_path(fork, goal)
            if path is None:
                outcomes["no path"] += 1
                continue
            if not path:
                outcomes["at the pose"] += 1
                continue
            steps: list = []
            if not step_all(fork, [Act(a) for a in path], steps):
                outcomes["refused"] += 1
                continue
            steps.append(ob.observe_compact(fork))
            out.append(Recovery(key, traj.task_id, nav, start, tuple(path), compact_steps(steps)))
            outcomes["kept"] += 1
    return out


def recover_all(trajectories: Sequence[Trajectory], lib: SceneLibrary, per_run: int = 2, workers: int = 2,
                progress: bool = True, object_memory: bool = False) -> tuple[list[Recovery], Counter[str]]:
    """`recover_trajectory` for every trajectory (over `workers` processes), and the outcomes summed."""
    return over_trajectories(trajectories, lib, partial(_recover, per_run=per_run), workers, progress,
                             "navigation recoveries", object_memory)


def _recover(make: Callable[[Trajectory], World], t: Trajectory, outcomes: Counter[str], per_run: int
             ) -> list[Recovery]:
    return recover_trajectory(make, t, per_run, outcomes=outcomes)


__all__ = ["Recovery", "recover_all", "recover_trajectory", "recovery_id"]
