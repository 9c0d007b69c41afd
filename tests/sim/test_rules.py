"""The rule table: one rule per ALFRED action, navigation shared with the planner, appliances as data."""

from __future__ import annotations

import copy

from sl3.alfred.constants import ACTIONS, CONTENTS_CHANGES, NAVIGATION_ACTIONS, OPENABLE_CLASSES, TOGGLEABLE_CLASSES
from sl3.sim.actions import Act, to_act
from sl3.sim.geometry import AgentPose
from sl3.sim.planner import successors
from sl3.sim.rules import RULES, Find, Require
from tests.sim.test_sim_support import by_type, world


def test_one_rule_per_action_with_reasons() -> None:
    assert set(RULES) == set(ACTIONS)
    for name, rule in RULES.items():
        assert all(isinstance(s, (Require, Find)) and s.reason for s in rule.preconditions), name
        assert rule.effects, name


def test_planner_successors_are_what_the_world_accepts() -> None:
    """Independent reference: apply each navigation action in a copy of the world placed at the pose."""
    t = by_type("pick_and_place_simple")
    w = world(t)
    cells = sorted(w.scene.navigable)[::7][:12]
    for ix, iz in cells:
        for rot in (0, 90, 180, 270):
            for hor in (-30, 0, 60):
                p = AgentPose(ix, iz, rot, hor)
                got = dict(successors(p, w.scene.navigable))
                want = {}
                for a in NAVIGATION_ACTIONS:
                    w2 = copy.copy(w)
                    w2.pose, w2._view = p, None
                    ok, reason, _, _ = w2.apply(Act(a))
                    assert ok == (w.check(Act(a), pose=p)[0] == ""), (a, reason)
                    if ok:
                        want[a] = w2.pose
                assert got == want, p


def test_object_kinds_follow_the_constants() -> None:
    w = world(by_type("pick_clean_then_place_in_recep"))
    for o in w.objects:
        assert o.openable == (o.cls in OPENABLE_CLASSES) and o.toggleable == (o.cls in TOGGLEABLE_CLASSES)
        assert o.receptacle == (o.cls in w.accepts)
    assert {ch.flag for ch in CONTENTS_CHANGES} == {"hot", "cold", "clean"}


def _run_until(t, action: str):
    """The world just before the expert's first `action`, that action and the expert's last PutObject before."""
    w = world(t)
    k = next(i for i, a in enumerate(t.low_actions) if a.action == action)
    for a in t.low_actions[:k]:
        assert w.apply(to_act(a))[0]
    put = next((a for a in reversed(t.low_actions[:k]) if a.action == "PutObject"), None)
    return w, t.low_actions[k], put


def test_faucet_cleans_what_is_in_the_basin() -> None:
    w, toggle, put = _run_until(by_type("pick_clean_then_place_in_recep"), "ToggleObjectOn")
    basin = w.resolve(put.receptacle_id)  # where the expert put the object to wash
    assert basin is not None and basin.cls == "SinkBasin"
    inside = [w.objects[i] for i in basin.contents]
    assert w.resolve(put.object_id) in inside and not any(o.clean for o in inside)
    ok, reason, faucet, _ = w.apply(to_act(toggle))
    assert ok, reason
    assert faucet.cls == "Faucet" and all(o.clean and not o.is_dirty for o in inside)


def test_fridge_cools_on_close_and_a_failed_close_changes_nothing() -> None:
    w, close, _ = _run_until(by_type("pick_cool_then_place_in_recep"), "CloseObject")
    fridge = w.resolve(close.object_id)
    assert fridge is not None and fridge.cls == "Fridge" and fridge.is_open
    inside = [w.objects[i] for i in fridge.contents]
    assert inside and all(o.cold for o in inside)  # put into the fridge: cooled already
    for o in inside:
        o.cold = False
    assert w.apply(to_act(close))[0] and all(o.cold for o in inside)
    for o in inside:
        o.cold = False
    ok, reason, _, _ = w.apply(to_act(close))
    assert not ok and reason.endswith("is already closed") and not any(o.cold for o in inside)
