"""Object memory (`data.object_memory`): the observation also lists what the agent saw earlier in the
episode; checked against an independent record of what each step's observation listed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sl3.alfred.language import OBJECT_CLASSES
from sl3.sim import observation as ob
from sl3.sim.env import AlfredEnv
from sl3.sim.replay import replay_trajectory
from sl3.sim.world import World, to_act
from tests.sim.test_sim_support import data_dir, library, samples

FAR, FAR_DIST, BEARING = ob.OBJECT_FEATURES - 2, ob.OBJECT_FEATURES - 1, ob.NUM_CLASSES + 3


def memory_world(t: object) -> World:
    lib = library()
    return World(lib.for_trajectory(t), t, lib.constants, object_memory=True)


def test_remembered_rows_are_exactly_the_objects_seen_before_and_out_of_the_far_window() -> None:
    remembered_somewhere = 0
    for t in samples()[:4]:
        w, plain = memory_world(t), World(library().for_trajectory(t), t, library().constants)
        listed_before: set[str] = set()  # object ids any earlier observation listed: the reference record
        for a in t.low_actions:
            o, p = ob.observe(w), ob.observe(plain)
            near, rest = ob.listed_order(w)
            n_plain = int(p["obs_mask"].sum())
            # without memory the rows are the plain world's, and memory only appends after them
            assert np.array_equal(o["obs_feats"][:n_plain], p["obs_feats"][:n_plain])
            assert ob.features_text(o["obs_feats"], o["obs_mask"], o["state_feats"]) == ob.observation_text(w)
            v = w.view()
            memory = ob.memory_order(w, near + ob.far_order(w, len(near)))
            assert len(memory) <= ob.MAX_MEMORY and int(o["obs_mask"].sum()) == n_plain + len(memory)
            for k, i in enumerate(memory):
                obj = w.objects[i]
                row = o["obs_feats"][n_plain + k]
                assert obj.object_id in listed_before and not w.hidden(obj)
                assert OBJECT_CLASSES[int(np.argmax(row[: ob.NUM_CLASSES]))] == obj.cls
                assert row[FAR] == 1.0
                d, b = float(v.dist[i]), float(v.bearing[i])
                assert d > ob.FAR_RANGE or abs(b) > ob.HALF_FOV  # outside the window the far rows cover
                assert abs(row[BEARING] * ob.ANGLE_SCALE - b) < 1e-3
                assert abs(row[FAR_DIST] * ob.FAR_RANGE - min(d, ob.MEMORY_RANGE)) < 1e-3
            # nearest first; distances equal to 1e-6 (the same point reached by another sum's rounding) are
            # ordered by object id, so that the order does not hang on the last bit of a float
            keys = [(round(float(v.dist[i]), 6), w.objects[i].object_id) for i in memory]
            assert keys == sorted(keys)
            remembered_somewhere += bool(memory)
            listed_before |= {w.objects[i].object_id for i in near + ob.far_order(w, len(near))}
            w.apply(to_act(a))
            plain.apply(to_act(a))
    assert remembered_somewhere > 20  # the expert turns away from what it saw: memory is not idle


def test_a_refused_action_adds_nothing_and_the_world_forgets_nothing() -> None:
    t = samples()[0]
    w = memory_world(t)
    for a in t.low_actions[:10]:
        w.apply(to_act(a))
    before = set(w.seen)
    ok, *_ = w.apply(to_act({"action": "PickupObject", "object": "NoSuchObject|0|0|0"}))
    assert not ok and w.seen == before
    w.apply(to_act("RotateLeft"))
    assert before <= w.seen


def test_env_reset_with_a_prefix_sees_what_the_cached_replay_saw(tmp_path: Path) -> None:
    """Training reads the replay's cache, the online protocol the env after an expert prefix: both must
    build the same observation, memory included."""
    t = samples()[2]
    env = AlfredEnv(data_dir(), split=None, object_memory=True)
    rep = replay_trajectory(World(env.scenes.for_trajectory(t), t, env.scenes.constants, object_memory=True), t)
    assert rep.obs is not None
    states, counts, clss, rows = rep.obs
    offsets = np.concatenate([[0], np.cumsum(counts)])
    for n in (0, len(t.low_actions) // 2, len(t.low_actions) - 1):
        obs, _ = env.reset(options={"trajectory": t, "expert_steps": n})
        feats, mask = ob.expand_objects(clss[offsets[n]:offsets[n + 1]], rows[offsets[n]:offsets[n + 1]])
        assert np.array_equal(obs["obs_mask"], mask)
        assert np.allclose(obs["obs_feats"], feats, atol=1e-6)
    plain = AlfredEnv(data_dir(), split=None)
    obs_plain, _ = plain.reset(options={"trajectory": t, "expert_steps": len(t.low_actions) - 1})
    assert obs_plain["obs_mask"].sum() < obs["obs_mask"].sum()
