"""Observation tensors: shapes, and the text decoded from them equals the text of the state."""

from __future__ import annotations

import numpy as np

from sl3.sim import observation as ob
from sl3.alfred.language import OBJECT_CLASSES
from sl3.sim.world import to_act
from tests.sim.test_sim_support import samples, world


def test_constants() -> None:
    assert ob.OBJECT_FEATURES > len(OBJECT_CLASSES) and ob.STATE_FEATURES > len(OBJECT_CLASSES)
    assert ob.MAX_OBJECTS >= 32


def test_tensors_match_text_along_expert_episodes() -> None:
    for t in samples()[:4]:
        w = world(t)
        for a in t.low_actions:
            o = ob.observe(w)
            assert (
                o["obs_feats"].shape == (ob.MAX_OBJECTS, ob.OBJECT_FEATURES)
                and o["obs_feats"].dtype == np.float32
            )
            assert o["obs_mask"].shape == (ob.MAX_OBJECTS,) and o["obs_mask"].dtype == bool
            assert o["state_feats"].shape == (ob.STATE_FEATURES,)
            assert not o["obs_feats"][~o["obs_mask"]].any()
            assert ob.features_text(o["obs_feats"], o["obs_mask"], o["state_feats"]) == ob.observation_text(w)
            # class one-hot: one per listed object; the visible classes, then far ones (far flag set)
            v = w.view()
            vis = sorted(w.objects[i].cls for i in np.flatnonzero(v.visible))[: ob.MAX_OBJECTS]
            rows = o["obs_feats"][o["obs_mask"]]
            far = rows[:, ob.OBJECT_FEATURES - 2] > 0.5
            got = sorted(OBJECT_CLASSES[int(np.argmax(r[: ob.NUM_CLASSES]))] for r in rows[~far])
            if len(vis) <= ob.MAX_OBJECTS:
                assert got == vis
            assert not far[: int((~far).sum())].any()  # far rows come after the ones in reach
            for r in rows[far]:
                assert r[ob.NUM_CLASSES] <= 1.0 and r[-1] <= 1.0 + 1e-6  # capped at reach; within FAR_RANGE
                assert abs(r[ob.NUM_CLASSES + 3]) <= 1.0 + 1e-6  # in the field of view
            # free space: MoveAhead succeeds exactly where the observation says the cell ahead is free
            ahead = o["state_feats"][ob.STATE_FEATURES - 4] > 0.5
            assert ahead == (w.check(to_act("MoveAhead"))[0] == "")
            w.apply(to_act(a))


def test_held_object_in_state() -> None:
    t = samples()[1]
    w = world(t)
    for a in t.low_actions:
        w.apply(to_act(a))
        if a.action == "PickupObject":
            break
    s = ob.observe(w)["state_feats"]
    assert (
        s[ob.NUM_CLASSES] == 1.0
        and OBJECT_CLASSES[int(np.argmax(s[: ob.NUM_CLASSES]))] == w.held_object().cls
    )
    assert "holding the" in ob.observation_text(w)
