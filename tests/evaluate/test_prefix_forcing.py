"""Subtask k of a flat policy continues the task where the expert stopped (ALFRED's subgoal evaluation):
online and offline, the expert's actions a_1..a_cut and the observations before each are forced through
pi_E first (`Policy.start_executor`). (SL)^3's executor is never forced: each subtask starts fresh.

The stand-in pi_E continues the demonstration from wherever its history stops: forced on the prefix it
solves every subtask; started fresh (the protocol before) it replays the demonstration from a_1.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sl3.interface import Observations
from sl3.evaluate.agent import Agent, expert_observations
from sl3.evaluate.offline import offline_subtasks
from sl3.evaluate.online import online_subtasks
from sl3.evaluate.runner import eval_demos
from sl3.policies.baselines import Seq2SeqPolicy
from sl3.policies.sl3 import SL3Policy


@dataclass
class _Out:
    action: Any
    stop: bool


class ContinuingExecutor:
    """pi_E stand-in whose state is how many of the demonstration's actions it has seen or done; `force`
    checks it is forced on the demonstration and keeps the observations it was forced with."""

    def __init__(self, actions: list[Any], allow_force: bool = True) -> None:
        self.actions, self.allow_force = actions, allow_force
        self.forced: list[tuple[int, np.ndarray]] = []  # (step, state_feats) of each forced step

    def start(self, description: str) -> int:
        return 0

    def force(self, state: int, obs_feats: Any, obs_mask: Any, state_feats: Any, action: Any) -> tuple[float, int]:
        assert self.allow_force, "this executor must never be forced"
        assert action == self.actions[state]
        self.forced.append((state, np.asarray(state_feats)))
        return 0.0, state + 1

    def fork(self, state: int) -> int:
        return state

    def step(self, state: int, *obs: Any, **_: Any) -> tuple[_Out, int]:
        if state >= len(self.actions):
            return _Out(None, True), state
        return _Out(self.actions[state], False), state + 1

    def decode_segment(self, description: str, observations: Any, max_steps: int | None = None,
                       state: int | None = None) -> list[Any]:
        i = 0 if state is None else state
        return list(self.actions[i : i + (max_steps or len(self.actions))])


class UnforcedSeq2Seq(Seq2SeqPolicy):
    """seq2seq as it was evaluated before: restarted on the whole task for every subtask."""

    forces_prefix = False

    def start_executor(self, description: str, prefix_observations: Any = None, prefix_actions: Any = ()) -> Any:
        return self.executor.start(description)


class ScriptController:
    def __init__(self, n_steps: int) -> None:
        self.n_steps = n_steps

    def next_descriptions(self, goals: list[str], prefixes: list[list[str]]) -> list[str]:
        return [str(len(p)) if len(p) < self.n_steps else "" for p in prefixes]


@pytest.fixture(scope="module")
def setting(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, list[Any], Any]:
    from sl3.domains.alfred import AlfredDomain

    demos = eval_demos(data_dir, "valid_seen", 4, False)[:2]
    domain = AlfredDomain(data_dir)
    store = domain.observations(demos, tmp_path_factory.mktemp("obs") / "obs.npz")
    return domain.make_env(max_steps=1000), demos, store


def test_flat_policy_online_continues_the_expert(setting: tuple[Any, list[Any], Any]) -> None:
    env, demos, store = setting
    for d in demos:
        ex = ContinuingExecutor(list(d.actions))
        sub = online_subtasks(Agent(Seq2SeqPolicy(executor=ex)), env, [d], max_steps=100)
        assert sub["skipped_expert_prefix_failed"] == 0
        assert sub["mean"]["rate"] == 1.0 and sub["mean"]["n"] == len(d.trajectory.subgoals)
        # each expert step was forced once (subtask k continues subtask k-1's forced prefix), with the env's
        # own observations, which are the observation store's (what offline forces)
        assert [t for t, _ in ex.forced] == list(range(d.gold_boundaries[-1]))
        rows = store.demo(d.episode_id).state_feats.numpy()
        for t, s in ex.forced:
            np.testing.assert_array_equal(s, rows[t])
        before = online_subtasks(Agent(UnforcedSeq2Seq(executor=ContinuingExecutor(list(d.actions)))), env, [d])
        assert before["mean"]["rate"] < 1.0  # replaying from a_1 misses later subtasks


def test_flat_policy_offline_continues_the_expert(setting: tuple[Any, list[Any], Any]) -> None:
    _, demos, store = setting
    for d in demos:
        res = offline_subtasks(Agent(Seq2SeqPolicy(executor=ContinuingExecutor(list(d.actions)))), [d], store)
        assert res["mean"]["rate"] == 1.0
        before = offline_subtasks(Agent(UnforcedSeq2Seq(executor=ContinuingExecutor(list(d.actions)))), [d], store)
        assert before["mean"]["rate"] < 1.0


def test_expert_observations_are_the_replayed_states(setting: tuple[Any, list[Any], Any]) -> None:
    env, demos, _ = setting
    d = demos[0]
    seen = expert_observations(env, d.trajectory)
    assert len(seen) == len(d.actions)
    for t in (0, d.gold_boundaries[0], len(d.actions) - 1):
        obs, _ = env.reset(options={"trajectory": d.trajectory, "expert_steps": t})
        for key in ("obs_feats", "obs_mask", "state_feats"):
            np.testing.assert_array_equal(seen[t][key], obs[key])
    assert len(Observations.stack(seen[:3])) == 3


def test_sl3_is_never_forced(setting: tuple[Any, list[Any], Any]) -> None:
    """(SL)^3's segments are independent (paper eq. 1): online and offline, no prefix reaches pi_E, and each
    subtask's rollout starts from `executor.start` as before."""
    env, demos, store = setting
    d = demos[0]
    ex = ContinuingExecutor(list(d.actions), allow_force=False)
    policy = SL3Policy(controller=ScriptController(d.num_segments), executor=ex)
    assert not policy.forces_prefix
    on = online_subtasks(Agent(policy), env, [d], max_steps=100)
    off = offline_subtasks(Agent(policy), [d], store)
    # started fresh, this stand-in replays from a_1: subtask 1 (a GoTo) is solved, the first later
    # interaction is not
    assert on["mean"]["n"] == off["mean"]["n"] == len(d.trajectory.subgoals)
    assert on["mean"]["rate"] < 1.0 and off["mean"]["rate"] < 1.0 and not ex.forced
