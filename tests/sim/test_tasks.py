"""Goal and subgoal conditions: the expert satisfies them, near-misses do not."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from sl3.alfred.records import Subgoal, Trajectory
from sl3.sim.scene import SceneLibrary
from sl3.sim.world import World, to_act
from sl3.sim.tasks import goal_conditions, goal_satisfied, subgoal_classes, subgoal_satisfied
from tests.sim.test_sim_support import by_type, samples, world


def _replay(t):
    w = world(t)
    for a in t.low_actions:
        ok, reason, _, _ = w.apply(to_act(a))
        assert ok, (a, reason)
    return w


def _expert_meets_goal_and_subgoals(t: Trajectory, w: World, closed_ok: bool = False) -> int:
    """Replays the expert in `w`, checking each subgoal where its actions end and the goal at the end (and
    not at the start). With `closed_ok`, a GotoLocation leg that ends before a closed receptacle holding its
    target (out of view until the expert's next action opens it) must instead hold once that action is done;
    the number of such legs."""
    assert not goal_satisfied(w), t.task_type
    sg, acts, deferred = t.subgoals, t.low_actions, 0
    deferred_goto: Subgoal | None = None
    for i, a in enumerate(acts):
        assert w.apply(to_act(a))[0]
        if deferred_goto is not None:  # the receptacle is open now: its contents are in view
            assert subgoal_satisfied(w, deferred_goto), (t.task_type, deferred_goto)
            deferred_goto = None
        if i + 1 == len(acts) or acts[i + 1].high_idx != a.high_idx:
            if closed_ok and not subgoal_satisfied(w, sg[a.high_idx]) and _before_closed_target(w, t, i):
                deferred_goto, deferred = sg[a.high_idx], deferred + 1
                continue
            assert subgoal_satisfied(w, sg[a.high_idx]), (t.task_type, sg[a.high_idx])
    assert goal_satisfied(w), t.task_type
    return deferred


def _before_closed_target(w: World, t: Trajectory, i: int) -> bool:
    """The leg ending at action i is a GotoLocation whose next action opens a closed receptacle holding an
    instance of the leg's class."""
    goto, nxt = t.subgoals[t.low_actions[i].high_idx], t.low_actions[i + 1]
    rec = w.resolve(nxt.object_id) if nxt.action == "OpenObject" else None
    return (goto.action == "GotoLocation" and rec is not None and not rec.is_open
            and any(w.objects[k].cls == subgoal_classes(goto)[0] for k in rec.contents))


def test_every_expert_reaches_its_goal_and_subgoals() -> None:
    """One expert per task type of the fixture. GotoLocation is met when its class is in view, which an
    object inside a closed receptacle cannot be: the fixture's first pick_and_place_with_movable_recep expert
    goes to the closed microwave holding the apple (and opens it next), so such a leg is checked after the
    opening, and only that one is allowed."""
    deferred = sum(_expert_meets_goal_and_subgoals(t, world(t), closed_ok=True) for t in samples())
    assert deferred == 1


def test_every_official_sample_reaches_its_goal_and_subgoals(full_data: Path) -> None:
    """The 7 official raw samples, one per task type, every subgoal met where its actions end."""
    from sl3.alfred.official import load_official

    trajs = load_official(full_data / "raw_samples", "train").trajectories
    assert len({t.task_type for t in trajs}) == 7
    lib = SceneLibrary.from_trajectories(full_data, trajs)
    for t in trajs:
        assert _expert_meets_goal_and_subgoals(t, World(lib.for_trajectory(t), t, lib.constants)) == 0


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


def _goto_rule_counts(trajs: list[Trajectory], make_world: Callable[[Trajectory], World]) -> dict[str, int]:
    """Over the experts' GotoLocation legs: legs n, ALFRED's test met where a leg ends (end_ok) and where it
    begins (start_ok), class visibility where it begins (start_visible), legs ending on the planner's target
    pose (at_pose)."""
    from sl3.sim.tasks import alfred_goto_satisfied, goto_target_pose

    c = dict.fromkeys(("n", "end_ok", "start_ok", "start_visible", "at_pose"), 0)
    for t in trajs:
        w = make_world(t)
        sg = t.subgoals
        for i, a in enumerate(t.low_actions):
            first = i == 0 or t.low_actions[i - 1].high_idx != a.high_idx
            if first and sg[a.high_idx].action == "GotoLocation":
                c["start_ok"] += alfred_goto_satisfied(w, sg, a.high_idx)
                c["start_visible"] += subgoal_satisfied(w, sg[a.high_idx])
            if not w.apply(to_act(a))[0]:
                break
            last = i + 1 == len(t.low_actions) or t.low_actions[i + 1].high_idx != a.high_idx
            if last and sg[a.high_idx].action == "GotoLocation":
                c["n"] += 1
                c["end_ok"] += alfred_goto_satisfied(w, sg, a.high_idx)
                p = w.pose
                c["at_pose"] += goto_target_pose(sg[a.high_idx]) == (p.ix, p.iz, p.rotation, p.horizon)
    return c


def _check_goto_rule(c: dict[str, int]) -> None:
    from sl3.sim.tasks import GOTO_REACH

    n = c["n"]
    assert GOTO_REACH == 3
    assert c["at_pose"] >= 0.98 * n  # the leg ends on the planner's target pose: the location string is read right
    assert c["end_ok"] >= 0.98 * n and c["start_ok"] <= 0.03 * n and c["start_visible"] >= 0.1 * n


def test_alfred_goto_rule_holds_after_the_expert_leg_and_rarely_before(data_dir: Path) -> None:
    """ALFRED's GotoLocation test (next subgoal's object in view, near the planner's target pose): the
    expert meets it where its navigation leg ends and almost never where the leg begins, unlike the
    class-visibility test. On every episode of the fixture's valid_seen: 64 / 65 legs at the end, 0 at the
    start, against 9 / 65 at the start for class visibility."""
    from sl3.alfred.data import load_split

    c = _goto_rule_counts(list(load_split(data_dir, "valid_seen").trajectories), world)
    assert c["n"] >= 60
    _check_goto_rule(c)


def test_alfred_goto_rule_on_full_valid_seen(full_data: Path) -> None:
    """As above on every 5th episode of the full valid_seen (on all of it: 792 / 794 at the end, 6 / 794 at
    the start, against 186 / 794 at the start for class visibility)."""
    from sl3.alfred.data import load_split

    trajs = list(load_split(full_data, "valid_seen").trajectories[::5])
    lib = SceneLibrary.from_trajectories(full_data, trajs)
    c = _goto_rule_counts(trajs, lambda t: World(lib.for_trajectory(t), t, lib.constants))
    assert c["n"] > 100
    _check_goto_rule(c)


def test_goto_target_pose_parses_alfred_locations() -> None:
    from sl3.alfred.records import FrozenDict, Subgoal
    from sl3.sim.tasks import goto_target_pose

    sg = Subgoal(0, "GotoLocation", ("dresser",), FrozenDict({"action": "GotoLocation", "location": "loc|9|6|1|45"}))
    assert goto_target_pose(sg) == (9, 6, 90, 45)
    assert goto_target_pose(Subgoal(0, "GotoLocation", ("x",), FrozenDict({}))) is None
