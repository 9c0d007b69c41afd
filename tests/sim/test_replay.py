"""Expert replay: the 7 raw samples and a slice of train succeed; the cache round-trips exactly."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sl3.sim import observation as ob
from sl3.sim.replay import (
    load_observation_cache,
    replay_all,
    replay_trajectory,
    summarize,
    write_observation_cache,
)
from tests.sim.test_sim_support import library, samples, train_head, world


def test_raw_samples_replay() -> None:
    assert len({t.task_type for t in samples()}) == 7
    for t in samples():
        r = replay_trajectory(world(t), t)
        assert r.success, r.failure


def test_train_subset_replays_and_false_accepts_are_rare(tmp_path: Path) -> None:
    trajs = train_head()
    results = replay_all(trajs, library(), workers=1, keep_obs=True, progress=False)
    s = summarize("train", results)
    assert s["trajectories"] == len(trajs)
    assert s["success_rate"] >= 0.9, s["failures"]
    assert 0.0 <= s["false_accept_rate"] < 0.3
    path = write_observation_cache(tmp_path / "train.npz", "train", results)
    cache = load_observation_cache(path)
    assert len(cache) == len(trajs)
    # exact: the cache gives what observe() gives at each step
    t = trajs[0]
    feats, mask, state = cache[t.task_id]
    assert feats.shape == (len(t.low_actions), ob.MAX_OBJECTS, ob.OBJECT_FEATURES)
    assert mask.shape == (len(t.low_actions), ob.MAX_OBJECTS) and state.shape == (
        len(t.low_actions),
        ob.STATE_FEATURES,
    )
    w = world(t)
    from sl3.sim.world import to_act

    for i, a in enumerate(t.low_actions):
        o = ob.observe(w)
        assert np.array_equal(o["obs_feats"], feats[i]) and np.array_equal(o["obs_mask"], mask[i])
        assert np.array_equal(o["state_feats"], state[i])
        w.apply(to_act(a))
