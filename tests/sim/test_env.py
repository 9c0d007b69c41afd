"""The gymnasium registration: gymnasium.make("sl3/ALFRED-v0") builds AlfredEnv, plays an expert like it,
draws its episodes with the seed, passes gymnasium's check_env, and its observations lie in its bounded
space; the examples of docs/simulator.md run."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sl3.sim
from sl3.errors import UsageError
from sl3.sim import observation as ob
from sl3.sim.bounds import UNKNOWN
from sl3.sim.env import AlfredEnv
from sl3.sim.soak import random_action
from tests.sim.test_sim_support import by_type, data_dir

DOC = Path(__file__).resolve().parents[2] / "docs" / "simulator.md"


def test_gymnasium_make_resets_on_a_trajectory_and_steps() -> None:
    assert sl3.sim.ENV_ID == "sl3/ALFRED-v0"
    env = gymnasium.make("sl3/ALFRED-v0", data_dir=data_dir())
    ref = AlfredEnv(data_dir())  # independent reference: the class built directly
    assert isinstance(env.unwrapped, AlfredEnv) and env.spec is not None and env.spec.id == "sl3/ALFRED-v0"
    t = by_type("look_at_obj_in_light")
    obs, info = env.reset(seed=0, options={"trajectory": t})
    want, want_info = ref.reset(seed=0, options={"trajectory": t})
    assert info == want_info and all(np.array_equal(obs[k], want[k]) for k in want)
    obs0 = obs
    rewards = []
    for a in t.low_actions:
        obs, reward, terminated, truncated, info = env.step(a)
        want, want_reward, *_ = ref.step(a)
        assert info["success"], info
        assert all(obs[k].tobytes() == want[k].tobytes() for k in want if k != "mission") and reward == want_reward
        assert obs["mission"] == want["mission"] == obs0["mission"]  # the goal stays the episode's
        rewards.append(reward)
    assert terminated and not truncated and info["goal_satisfied"]
    assert rewards.count(1.0) == 1 and rewards[-1] == 1.0  # the goal first holds at the expert's last step
    assert env.unwrapped.observation_text() == ref.observation_text()


def test_check_env_passes_unwrapped_and_wrapped() -> None:
    env = gymnasium.make("sl3/ALFRED-v0", split="valid_seen", data_dir=data_dir())
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # every warning of the checker is a failure on the raw env
        check_env(env.unwrapped)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    # the only remark on the wrapped env is that it is wrapped (gymnasium recommends checking env.unwrapped)
    assert all("different from the unwrapped version" in str(w.message) for w in caught), caught


def test_the_observation_carries_the_episodes_goal_text() -> None:
    """As Minigrid's "mission": the goal of the annotation evaluation uses (the first with one step per
    subgoal), or the one asked for; always inside the observation space."""
    from sl3.alfred.demos import build_demonstrations
    from sl3.sim.env import mission_text

    env = gymnasium.make("sl3/ALFRED-v0", split="valid_seen", data_dir=data_dir())
    space = env.observation_space
    for index in range(0, len(env.unwrapped.episodes), 25):
        obs, info = env.reset(options={"index": index})
        t = env.unwrapped.trajectory
        demo = build_demonstrations([t])[0]  # the demonstration `sl3 evaluate` scores for this trajectory
        assert obs["mission"] == demo.goal and info["annotation"] == demo.ann_index and obs in space
        obs, *_ = env.step(t.low_actions[0])
        assert obs["mission"] == demo.goal
        last = len(t.anns) - 1
        assert env.reset(options={"index": index, "annotation": last})[0]["mission"] == " ".join(t.anns[last].task_desc.split())
    with pytest.raises(UsageError, match="annotation"):
        env.reset(options={"index": 0, "annotation": 99})
    assert mission_text("  Put  the café\n mug ☕ away ") == "Put the cafe mug away" and mission_text("x" * 999) == "x" * 512


def test_seeded_reset_draws_episodes_of_the_split() -> None:
    env = gymnasium.make("sl3/ALFRED-v0", split="valid_seen", data_dir=data_dir())
    ids = [env.reset(seed=s)[1]["task_id"] for s in range(12)]
    assert ids == [env.reset(seed=s)[1]["task_id"] for s in range(12)]  # the same seed, the same episode
    assert len(set(ids)) >= 8
    _, info = env.reset(seed=3)
    chain = [env.reset()[1]["task_id"] for _ in range(5)]
    env.reset(seed=3)
    assert chain == [env.reset()[1]["task_id"] for _ in range(5)]  # unseeded resets continue the RNG
    episodes = env.unwrapped.episodes
    assert episodes[info["index"]].task_id == info["task_id"]
    _, info = env.reset(options={"index": 7})
    assert info["task_id"] == episodes[7].task_id == env.unwrapped.trajectory.task_id and info["index"] == 7
    for bad in ({"index": -1}, {"index": len(episodes)}, {"index": "3"}, {"trajectory": "x"},
                {"index": 0, "expert_steps": 10**6}):
        with pytest.raises(UsageError):
            env.reset(options=bad)
    with pytest.raises(UsageError, match="not found"):
        gymnasium.make("sl3/ALFRED-v0", split="valid_unsen", data_dir=data_dir())
    with pytest.raises(UsageError):
        AlfredEnv(data_dir(), max_steps=0)


def _steps_inside_the_bounds(data: Path, every: int, every_remembering: int) -> int:
    """Steps of expert replays (then 40 random actions) on every `every`-th valid_seen episode, and every
    `every_remembering`-th with the object memory, each checked inside the bounds; the number checked."""
    env = gymnasium.make("sl3/ALFRED-v0", split="valid_seen", data_dir=data)
    space = env.observation_space
    assert all(np.isfinite(space[k].low).all() and np.isfinite(space[k].high).all()
               for k in ("obs_feats", "state_feats"))
    # every column has a bound derived from its meaning (a new feature needs its line in sl3.sim.bounds)
    assert all((np.abs(space[k].high) < UNKNOWN).all() for k in ("obs_feats", "state_feats"))
    lo_o, hi_o = space["obs_feats"].low, space["obs_feats"].high
    lo_s, hi_s = space["state_feats"].low, space["state_feats"].high
    rng = np.random.default_rng(0)
    n = 0
    remembering = gymnasium.make("sl3/ALFRED-v0", split="valid_seen", data_dir=data, object_memory=True)
    # with the object memory too: remembered objects lie all around the agent and beyond FAR_RANGE
    for e, step in ((env, every), (remembering, every_remembering)):
        for index in range(0, len(e.unwrapped.episodes), step):
            e.reset(options={"index": index})
            world = e.unwrapped.world
            actions = list(e.unwrapped.trajectory.low_actions)
            ids = [o.object_id for o in world.objects]
            actions += [random_action(rng, ids) for _ in range(40)]
            for a in actions:
                e.step(a)
                raw = ob.observe(world)
                assert ((lo_o <= raw["obs_feats"]) & (raw["obs_feats"] <= hi_o)).all()
                assert ((lo_s <= raw["state_feats"]) & (raw["state_feats"] <= hi_s)).all()
                n += 1
    return n


def test_raw_observations_lie_in_the_bounded_space() -> None:
    """The bounds are true bounds: the world's observations before the env's clip lie inside them, on expert
    replays and on random actions (so the clip changes nothing). Every episode of the fixture's valid_seen
    (22; every third with the object memory): 2,671 steps."""
    assert _steps_inside_the_bounds(data_dir(), 1, 3) > 2500


def test_raw_observations_lie_in_the_bounded_space_on_full_valid_seen(full_data: Path) -> None:
    """As above on every 5th episode of the full valid_seen (every 15th with the object memory): floor plans
    and object layouts beyond the fixture's six."""
    assert _steps_inside_the_bounds(full_data, 5, 15) > 4000


def _doc_examples() -> list[str]:
    text = DOC.read_text()
    section = text[text.index("### The registered environment"):]
    section = section[: section.index("\n## ")]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_the_documented_examples_run(capsys: pytest.CaptureFixture[str]) -> None:
    examples = _doc_examples()
    assert len(examples) == 2 and all(len(e.strip().splitlines()) <= 11 for e in examples)
    for code in examples:
        exec(compile(code, str(DOC), "exec"), {})  # noqa: S102 - the documentation's own examples
    assert "goal satisfied: True" in capsys.readouterr().out
