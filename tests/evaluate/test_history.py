"""`sl3.evaluate.history`: an env's episode so far, as a policy that reads it when a step starts sees it."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch

from sl3.evaluate.agent import Agent
from sl3.evaluate.history import Recorded, history_length, prefix_of, recorded
from sl3.interface import ActionSpec, Observations
from sl3.policies.baselines import Seq2SeqPolicy
from sl3.policies.sl3 import SL3Policy
from sl3.sim.actions import executed_spec


def _obs(t: float) -> dict[str, Any]:
    return {"obs_feats": np.full((2, 3), t, np.float32), "obs_mask": np.array([True, False]),
            "state_feats": np.full((4,), t, np.float32), "mission": "do it"}


class CountingEnv:
    """Observation t after t steps (every feature = t); info names the action and no instance."""

    def __init__(self) -> None:
        self.t = 0
        self.world = "the world"

    def reset(self, **kw: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        self.t = kw.get("options", {}).get("start", 0)
        return _obs(self.t), {}

    def step(self, action: Any) -> tuple[Any, ...]:
        self.t += 1
        return _obs(self.t), 0.0, False, False, {"action": str(action), "success": True}


def _prefix_rows(n: int) -> Observations:
    return Observations.stack([_obs(t) for t in range(n)])


A, B, C = ActionSpec("MoveAhead"), ActionSpec("RotateLeft"), ActionSpec("PickupObject", "Apple")


def test_the_prefix_is_the_restored_actions_then_the_stepped_ones_with_the_observation_before_each() -> None:
    env = Recorded(CountingEnv(), keep=4)
    assert env.world == "the world"  # other attributes are the env's
    env.reset(options={"start": 3}, prefix=(_prefix_rows(3), (A, B, A)))
    assert env.prefix()[1] == (A, B, A)
    env.step(C)
    env.step(B)
    rows, acts = env.prefix()
    assert acts == (B, A, C, B)  # the last 4: two restored, two stepped
    assert rows is not None
    np.testing.assert_array_equal(rows.state_feats[:, 0].numpy(), [1, 2, 3, 4])
    assert rows.obs_mask.dtype == torch.bool
    env.reset(options={})
    assert env.prefix() == (None, ())
    full = Recorded(CountingEnv())  # keep None: all of it
    full.reset(prefix=(_prefix_rows(2), (A, B)))
    full.step(C)
    assert full.prefix()[1] == (A, B, C)
    with pytest.raises(ValueError, match="2 actions needs as many observations"):
        full.reset(prefix=(_prefix_rows(1), (A, B)))


def test_an_action_that_is_not_a_spec_needs_spec_of() -> None:
    env = Recorded(CountingEnv())
    env.reset()
    with pytest.raises(TypeError, match="spec_of"):
        env.step("MoveAhead")
    named = Recorded(CountingEnv(), spec_of=executed_spec)
    named.reset()
    named.step("MoveAhead")
    assert named.prefix()[1] == (ActionSpec("MoveAhead"),)


def test_executed_specs_are_the_demonstrations_classes() -> None:
    info = {"action": "PutObject", "object_id": "Apple|+01.2|+00.9|-00.3|AppleSliced_1",
            "receptacle_id": "Fridge|-02.10|+00.00|+01.07"}
    assert executed_spec("anything", info) == ActionSpec("PutObject", "AppleSliced", "Fridge")
    assert executed_spec(C, info) == C  # pi_E's own action as it chose it
    assert executed_spec("x", {"action": "PickupObject", "object_id": None}) == ActionSpec("PickupObject")


class _Config:
    def __init__(self, c: int) -> None:
        self.context_steps = c


class StartRecorder:
    """pi_E stand-in: records each step's context, moves ahead once per step, then stops."""

    def __init__(self, c: int) -> None:
        self.config = _Config(c)
        self.contexts: list[tuple[tuple[ActionSpec, ...], list[float]]] = []

    def start(self, description: str, context_actions: Any = (), context_observations: Any = None) -> int:
        rows = [] if context_observations is None else context_observations.state_feats[:, 0].tolist()
        self.contexts.append((tuple(context_actions), rows))
        return 0

    def step(self, state: int, *obs: Any, **_: Any) -> tuple[Any, int]:
        out = type("Out", (), {"stop": state >= 1, "action": None if state >= 1 else A})()
        return out, state + 1


class Steps:
    def next_descriptions(self, goals: list[str], prefixes: list[list[str]]) -> list[str]:
        return [f"step {len(p)}" if len(p) < 4 else "" for p in prefixes]


def test_the_public_agent_starts_each_step_on_its_own_last_actions() -> None:
    ex = StartRecorder(2)
    agent = Agent(SL3Policy(controller=Steps(), executor=ex), grounded=False)
    agent.reset("do it")
    env = CountingEnv()
    obs, _ = env.reset()
    while (a := agent.act(obs)) is not None:
        obs, *_ = env.step(a)
    # the context holds at most 2 actions, each with the observation it was taken from
    assert ex.contexts == [((), []), ((A,), [0.0]), ((A, A), [0.0, 1.0]), ((A, A), [1.0, 2.0])]


def test_how_much_each_policy_reads() -> None:
    assert history_length(SL3Policy(executor=StartRecorder(3))) == 3
    assert history_length(Seq2SeqPolicy(executor=StartRecorder(0))) is None  # a flat executor: everything
    plain = SL3Policy(executor=StartRecorder(0))
    assert history_length(plain) == 0 and not plain.reads_prefix
    env = CountingEnv()
    assert recorded(env, plain) is env and prefix_of(env) == (None, ())
