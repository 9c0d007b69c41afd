"""The gymnasium registration: gymnasium.make("sl3/ALFRED-v0") builds AlfredEnv and plays an expert like it."""

from __future__ import annotations

import gymnasium
import numpy as np

import sl3.sim
from sl3.sim.env import AlfredEnv
from tests.sim.test_sim_support import by_type, data_dir


def test_gymnasium_make_resets_on_a_trajectory_and_steps() -> None:
    assert sl3.sim.ENV_ID == "sl3/ALFRED-v0"
    env = gymnasium.make("sl3/ALFRED-v0", data_dir=data_dir())
    ref = AlfredEnv(data_dir())  # independent reference: the class built directly
    assert isinstance(env.unwrapped, AlfredEnv) and env.spec is not None and env.spec.id == "sl3/ALFRED-v0"
    t = by_type("look_at_obj_in_light")
    obs, info = env.reset(seed=0, options={"trajectory": t})
    want, want_info = ref.reset(seed=0, options={"trajectory": t})
    assert info == want_info and all(np.array_equal(obs[k], want[k]) for k in want)
    rewards = []
    for a in t.low_actions:
        obs, reward, terminated, truncated, info = env.step(a)
        want, want_reward, *_ = ref.step(a)
        assert info["success"], info
        assert all(obs[k].tobytes() == want[k].tobytes() for k in want) and reward == want_reward
        rewards.append(reward)
    assert terminated and not truncated and info["goal_satisfied"]
    assert rewards.count(1.0) == 1 and rewards[-1] == 1.0  # the goal first holds at the expert's last step
    assert env.unwrapped.observation_text() == ref.observation_text()
