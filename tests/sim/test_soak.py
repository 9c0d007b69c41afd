"""Soak: 10^5 random actions with random object references through the registered env, no exception."""

from __future__ import annotations

import gymnasium

import sl3.sim  # noqa: F401 - registers sl3/ALFRED-v0
from sl3.sim.soak import soak
from tests.sim.test_sim_support import data_dir

STEPS = 100_000


def test_soak_1e5_random_actions_raise_nothing() -> None:
    env = gymnasium.make("sl3/ALFRED-v0", split="valid_seen", data_dir=data_dir())
    res = soak(env, STEPS, seed=0)
    print(res.to_json())  # shown with -s: steps, exceptions, steps/s
    assert res.exceptions == 0, res.first_errors
    assert res.steps == STEPS and res.outside_space == 0
    assert res.resets > 500  # many episodes and floor plans, not one long walk
    assert 0 < res.refused < STEPS  # garbage references are refused, valid ones often accepted
