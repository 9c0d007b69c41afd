"""Goal and subgoal conditions: the expert satisfies them, near-misses do not."""

from __future__ import annotations

import dataclasses

from sl3.alfred.sim import to_act
from sl3.alfred.tasks import goal_conditions, goal_satisfied, subgoal_satisfied
from tests.alfred.test_sim_support import by_type, samples, world


def _replay(t):
    w = world(t)
    for a in t.low_actions:
        ok, reason, _, _ = w.apply(to_act(a))
        assert ok, (a, reason)
    return w


def test_every_expert_reaches_its_goal_and_subgoals() -> None:
    for t in samples():
        w = world(t)
        assert not goal_satisfied(w), t.task_type
        sg = t.subgoals
        for i, a in enumerate(t.low_actions):
            assert w.apply(to_act(a))[0]
            last = i + 1 == len(t.low_actions) or t.low_actions[i + 1].high_idx != a.high_idx
            if last:
                assert subgoal_satisfied(w, sg[a.high_idx]), (t.task_type, sg[a.high_idx])
        assert goal_satisfied(w), t.task_type


def test_wrong_receptacle_is_refused() -> None:
    t = by_type("pick_and_place_simple")
    w = _replay(t)
    p = dataclasses.replace(
        t.pddl_params, parent_target="Fridge" if t.pddl_params.parent_target != "Fridge" else "Sofa"
    )
    assert not goal_satisfied(w, params=p)


def test_wrong_object_class_is_refused() -> None:
    t = by_type("pick_and_place_simple")
    w = _replay(t)
    other = "Apple" if t.pddl_params.object_target != "Apple" else "Tomato"
    assert not goal_satisfied(w, params=dataclasses.replace(t.pddl_params, object_target=other))


def test_not_heated_is_refused() -> None:
    t = by_type("pick_heat_then_place_in_recep")
    w = _replay(t)
    assert goal_satisfied(w)
    for o in w.objects:
        o.hot = False
    met, total = goal_conditions(w)
    assert met < total and not goal_satisfied(w)


def test_place_without_cleaning_is_refused() -> None:
    t = by_type("pick_clean_then_place_in_recep")
    w = _replay(t)
    for o in w.objects:
        o.clean = False
    assert not goal_satisfied(w)


def test_two_objects_needed() -> None:
    t = by_type("pick_two_obj_and_place")
    w = world(t)
    puts = [i for i, a in enumerate(t.low_actions) if a.action == "PutObject"]
    for a in t.low_actions[: puts[0] + 1]:
        assert w.apply(to_act(a))[0]
    assert goal_conditions(w)[0] < goal_conditions(w)[1]


def test_light_must_be_on() -> None:
    t = by_type("look_at_obj_in_light")
    w = _replay(t)
    assert goal_satisfied(w)
    for o in w.objects:
        o.is_on = False
    assert not goal_satisfied(w)
