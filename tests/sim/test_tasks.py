"""Goal and subgoal conditions: the expert satisfies them, near-misses do not."""

from __future__ import annotations

import dataclasses

from sl3.sim.world import to_act
from sl3.sim.tasks import goal_conditions, goal_satisfied, subgoal_satisfied
from tests.sim.test_sim_support import by_type, samples, world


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


def test_alfred_goto_rule_holds_after_the_expert_leg_and_rarely_before(data_dir) -> None:
    """ALFRED's GotoLocation test (next subgoal's object in view, near the planner's target pose): the
    expert meets it where its navigation leg ends and almost never where the leg begins, unlike the
    class-visibility test (on all of valid_seen: 792 / 794 at the end, 6 / 794 at the start, against
    186 / 794 at the start for class visibility)."""
    from sl3.alfred.data import load_split
    from sl3.sim.tasks import GOTO_REACH, alfred_goto_satisfied, goto_target_pose

    trajs = load_split(data_dir, "valid_seen").trajectories[::5]
    end_ok = start_ok = start_visible = n = at_pose = 0
    for t in trajs:
        w = world(t)
        sg = t.subgoals
        for i, a in enumerate(t.low_actions):
            first = i == 0 or t.low_actions[i - 1].high_idx != a.high_idx
            if first and sg[a.high_idx].action == "GotoLocation":
                start_ok += alfred_goto_satisfied(w, sg, a.high_idx)
                start_visible += subgoal_satisfied(w, sg[a.high_idx])
            if not w.apply(to_act(a))[0]:
                break
            last = i + 1 == len(t.low_actions) or t.low_actions[i + 1].high_idx != a.high_idx
            if last and sg[a.high_idx].action == "GotoLocation":
                n += 1
                end_ok += alfred_goto_satisfied(w, sg, a.high_idx)
                p = w.pose
                at_pose += goto_target_pose(sg[a.high_idx]) == (p.ix, p.iz, p.rotation, p.horizon)
    assert n > 100 and GOTO_REACH == 3
    assert at_pose >= 0.98 * n  # the leg ends on the planner's target pose: the location string is read right
    assert end_ok >= 0.98 * n and start_ok <= 0.03 * n and start_visible >= 0.1 * n


def test_goto_target_pose_parses_alfred_locations() -> None:
    from sl3.alfred.records import FrozenDict, Subgoal
    from sl3.sim.tasks import goto_target_pose

    sg = Subgoal(0, "GotoLocation", ("dresser",), FrozenDict({"action": "GotoLocation", "location": "loc|9|6|1|45"}))
    assert goto_target_pose(sg) == (9, 6, 90, 45)
    assert goto_target_pose(Subgoal(0, "GotoLocation", ("x",), FrozenDict({}))) is None
