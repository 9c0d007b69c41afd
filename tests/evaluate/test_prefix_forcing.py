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



class SpyEnv:
    """The env, knowing the class-level actions of its episode so far: the restored expert prefix (from the
    trajectory, `action_spec`) and every action stepped (pi_E's as given, the expert's from the trajectory)."""

    def __init__(self, env: Any) -> None:
        self.env, self.history = env, []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__["env"], name)

    def reset(self, **kw: Any) -> Any:
        from sl3.alfred.language import action_spec

        opts = kw.get("options") or {}
        out = self.env.reset(**kw)
        n = opts.get("expert_steps", 0) or 0
        self.history = [action_spec(a) for a in opts["trajectory"].low_actions[:n]]
        return out

    def step(self, action: Any) -> Any:
        from sl3.alfred.language import action_spec
        from sl3.interface import ActionSpec

        out = self.env.step(action)
        self.history.append(action if isinstance(action, ActionSpec) else action_spec(action))
        return out


class ContextExecutor:
    """pi_E stand-in with a context of C actions (`ExecutorConfig.context_steps`): it records what each step
    was started on beside what the env's episode had done by then, then turns left twice and stops."""

    def __init__(self, c: int, env: SpyEnv | None = None) -> None:
        self.config = type("Config", (), {"context_steps": c})()
        self.env = env
        # (context actions, their observations' state rows, the env's last C actions then)
        self.started: list[tuple[tuple[Any, ...], np.ndarray | None, tuple[Any, ...] | None]] = []

    def start(self, description: str, context_actions: Any = (), context_observations: Any = None) -> int:
        acts = tuple(context_actions)[len(context_actions) - min(len(context_actions), self.config.context_steps):]
        rows = None
        if acts:
            rows = Observations.coerce(context_observations).state_feats.numpy()
            assert len(rows) >= len(context_actions)
            rows = rows[len(context_actions) - len(acts):len(context_actions)]
        truth = None if self.env is None else tuple(self.env.history[-self.config.context_steps:])
        self.started.append((acts, rows, truth))
        return 0

    def fork(self, state: int) -> int:
        return state

    def step(self, state: int, *obs: Any, **_: Any) -> tuple[_Out, int]:
        from sl3.interface import ActionSpec

        return (_Out(None, True), state) if state >= 2 else (_Out(ActionSpec("RotateLeft"), False), state + 1)

    def decode_segment(self, description: str, observations: Any, max_steps: int | None = None,
                       state: int | None = None) -> list[Any]:
        return []


def test_a_pi_e_with_a_context_reads_the_last_actions_online_and_offline(setting: tuple[Any, list[Any], Any]) -> None:
    """Online, every step's pi_E (subtask k's first, and each next one `continue_plan` writes) is started on
    the last C actions of the episode so far, the expert's restored prefix and the agent's own alike; the
    first one of subtask k with the observation store's rows before them. Offline, on the gold prefix's last
    C actions."""
    env, demos, store = setting
    d = demos[0]
    c = 3
    spy = SpyEnv(env)
    ex = ContextExecutor(c, spy)
    policy = SL3Policy(controller=ScriptController(d.num_segments), executor=ex)
    assert policy.reads_prefix and not policy.forces_prefix
    online_subtasks(Agent(policy), spy, [d], max_steps=100)
    assert len(ex.started) > d.num_segments  # continue_plan went on past some subtask
    assert all(acts == truth for acts, _, truth in ex.started)
    assert any(len(acts) == c and acts[-1].action == "RotateLeft" for acts, _, _ in ex.started)
    rows = store.demo(d.episode_id).state_feats.numpy()
    firsts = [(acts, obs) for acts, obs, _ in ex.started if not acts or acts[-1].action != "RotateLeft"]
    cuts = [0, *d.gold_boundaries]
    assert [a for a, _ in firsts] == [tuple(d.actions[max(0, b - c):b]) for b in cuts]
    for (acts, obs), b in zip(firsts, cuts):
        if acts:
            np.testing.assert_array_equal(obs, rows[b - len(acts):b])
    ex = ContextExecutor(c)
    offline_subtasks(Agent(SL3Policy(controller=ScriptController(d.num_segments), executor=ex)), [d], store)
    assert [a for a, _, _ in ex.started] == [tuple(d.actions[max(0, b - c):b]) for b in cuts]


def test_end_to_end_steps_read_the_agents_own_last_actions(setting: tuple[Any, list[Any], Any]) -> None:
    """End to end, pi_E of each plan step is started on the last C actions of the agent's own episode."""
    from sl3.evaluate.online import end_to_end
    from sl3.interface import ActionSpec

    env, demos, _ = setting
    d = demos[0]
    spy = SpyEnv(env)
    ex = ContextExecutor(3, spy)
    end_to_end(Agent(SL3Policy(controller=ScriptController(4), executor=ex)), spy, [d.trajectory], [d.goal])
    left = ActionSpec("RotateLeft")
    assert [a for a, _, _ in ex.started] == [(), (left, left), (left,) * 3, (left,) * 3]
    assert all(acts == truth for acts, _, truth in ex.started)
