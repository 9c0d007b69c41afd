"""Goal conditions of ALFRED's 7 task types and conditions of its subgoals (docs/design.md §3, §5).

Goals follow ALFRED's goal definitions (alfred/env/tasks.py), read from pddl_params:
- pick_and_place_simple: an object of class object_target (its slice when object_sliced) in a parent_target;
- pick_two_obj_and_place: two distinct such objects in parent_target receptacles;
- look_at_obj_in_light: holding an object_target while a toggle_target is on and in view;
- pick_clean/heat/cool_then_place_in_recep: such an object, cleaned/heated/cooled, in a parent_target;
- pick_and_place_with_movable_recep: such an object in an mrecep_target that is in a parent_target.
"In" means the receptacle is among the object's ancestors (AI2-THOR's parentReceptacles), never while held.
Cleaned/heated/cooled are the flags the simulator sets as ALFRED's env does (faucet on over the basin,
microwave toggled, fridge closed or filled), not the visual isDirty/temperature states.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sl3.alfred.constants import SLICE_PIECES
from sl3.alfred.language import class_from_arg, object_class
from sl3.alfred.records import PddlParams, Subgoal, Trajectory
from sl3.sim.geometry import AgentPose
from sl3.sim.planner import successors

if TYPE_CHECKING:
    from sl3.sim.state import Obj
    from sl3.sim.world import World

TASK_TYPES = (
    "pick_and_place_simple",
    "pick_two_obj_and_place",
    "look_at_obj_in_light",
    "pick_clean_then_place_in_recep",
    "pick_heat_then_place_in_recep",
    "pick_cool_then_place_in_recep",
    "pick_and_place_with_movable_recep",
)
_STATE_FLAG = {
    "pick_clean_then_place_in_recep": "clean",
    "pick_heat_then_place_in_recep": "hot",
    "pick_cool_then_place_in_recep": "cold",
}


def target_class(p: PddlParams) -> str:
    """The class the goal is about: object_target, or its sliced pieces' class when object_sliced."""
    if p.object_sliced:
        pieces = SLICE_PIECES.get(p.object_target)
        return pieces[0] if pieces is not None else p.object_target + "Sliced"
    return p.object_target


def _in(world: World, o: Obj, cls: str) -> bool:
    if world.held == o.idx or o.removed:
        return False
    return any(a.cls == cls for a in world.ancestors(o)) and not _held_inside(world, o)


def _held_inside(world: World, o: Obj) -> bool:
    return world.held is not None and any(a.idx == world.held for a in world.ancestors(o))


def goal_conditions(
    world: World, task_type: str | None = None, params: PddlParams | None = None
) -> tuple[int, int]:
    """(conditions met, conditions total) of the goal, in ALFRED's counting (a partial-credit measure)."""
    t = world.traj
    task_type = task_type or t.task_type
    p = params or t.pddl_params
    cls = target_class(p)
    objs = [o for o in world.objects if o.cls == cls and not o.removed]
    sliced_ok = (not p.object_sliced) or any(o.is_sliced for o in objs)
    if task_type == "look_at_obj_in_light":
        held = world.held_object()
        holding = held is not None and held.cls == cls
        view = world.view()
        lamp = any(o.cls == p.toggle_target and o.is_on and view.visible[o.idx] for o in world.objects)
        return int(holding) + int(lamp), 2
    if task_type == "pick_two_obj_and_place":
        n = sum(1 for o in objs if _in(world, o, p.parent_target))
        return min(n, 2) + int(sliced_ok and p.object_sliced), 2 + int(p.object_sliced)
    if task_type == "pick_and_place_with_movable_recep":
        best = 0
        for o in objs:
            for m in world.ancestors(o):
                if m.cls == p.mrecep_target:
                    best = max(best, 1 + int(_in(world, m, p.parent_target) and not _held_inside(world, o)))
        return best + int(sliced_ok and p.object_sliced), 2 + int(p.object_sliced)
    flag = _STATE_FLAG.get(task_type)
    placed = [o for o in objs if _in(world, o, p.parent_target)]
    if flag is None:  # pick_and_place_simple
        return int(bool(placed)) + int(sliced_ok and p.object_sliced), 1 + int(p.object_sliced)
    both = any(getattr(o, flag) for o in placed)
    any_state = any(getattr(o, flag) for o in objs)
    return int(both) + int(both or any_state) + int(sliced_ok and p.object_sliced), 2 + int(p.object_sliced)


def goal_satisfied(world: World, task_type: str | None = None, params: PddlParams | None = None) -> bool:
    """Whether the trajectory's goal (or the given task type and params) holds in the world now."""
    met, total = goal_conditions(world, task_type, params)
    return met == total


def subgoal_classes(sg: Subgoal) -> tuple[str, str | None]:
    """(object class, receptacle class or None) a subgoal is about; from the planner's ids when present."""
    pa = sg.planner_action
    obj = pa.get("objectId")
    if sg.action == "PutObject":
        rec = pa.get("receptacleObjectId")
        o = object_class(obj) if isinstance(obj, str) else class_from_arg(sg.args[0])
        r = object_class(rec) if isinstance(rec, str) else class_from_arg(sg.args[-1])
        return o, r
    if sg.action in ("CleanObject", "HeatObject", "CoolObject"):
        # the planner's objectId for these is the appliance; the object is the subgoal's argument
        obj = pa.get("cleanObjectId") if sg.action == "CleanObject" else None
        if isinstance(obj, str):
            return object_class(obj), None
        return (class_from_arg(sg.args[0]) if sg.args and sg.args[0] else ""), None
    if isinstance(obj, str) and sg.action != "GotoLocation":
        return object_class(obj), None
    return class_from_arg(sg.args[0]) if sg.args else "", None


GOTO_REACH = 3  # ALFRED's rewards.json: GotoLocationAction "min_reach_distance"


def goto_target_pose(sg: Subgoal) -> tuple[int, int, int, int] | None:
    """The planner's target pose of a GotoLocation subgoal, "loc|ix|iz|r|horizon" -> (ix, iz, 90 r, horizon)."""
    loc = sg.planner_action.get("location")
    if not isinstance(loc, str):
        return None
    parts = loc.split("|")
    try:
        ix, iz, r, h = (int(float(v)) for v in parts[1:5])
    except ValueError:
        return None
    return ix, iz, (r * 90) % 360, h


def goto_object(world: World, subgoals: tuple[Subgoal, ...] | list[Subgoal], k: int) -> Obj | None:
    """The object ALFRED's GoTo test for GotoLocation subgoal k wants in view (see alfred_goto_satisfied):
    the next subgoal's object; its receptacle where that object is held; the closed container an object
    hidden inside stands for. None without a next subgoal or where its object cannot be resolved."""
    nxt = subgoals[k + 1] if k + 1 < len(subgoals) else None
    pa = nxt.planner_action if nxt is not None else {}
    target = world.resolve(pa.get("objectId")) if isinstance(pa.get("objectId"), str) else None
    if target is not None and _in_hand(world, target):
        rec = pa.get("receptacleObjectId")
        target = world.resolve(rec) if isinstance(rec, str) else None
    # an object inside a closed fridge or cabinet cannot be seen before the next subgoal opens it: the
    # closed container stands in for it (AI2-THOR would report it invisible, failing even the expert)
    while target is not None and world.hidden(target) and target.parent is not None and not _in_hand(world, target):
        target = world.objects[target.parent]
    return target


def alfred_goto_satisfied(world: World, subgoals: tuple[Subgoal, ...] | list[Subgoal], k: int) -> bool:
    """ALFRED's own success test for GotoLocation subgoal k (alfred/env/reward.py, GotoLocationAction):
    the object of the next subgoal is visible and the agent is fewer than GOTO_REACH navigation actions
    from the planner's target pose.

    Where the next subgoal's object is held (a PutObject after the pickup), its receptacle must be visible
    instead, since seeing what it holds says nothing about where the agent stands; where it is inside a
    closed container, the container.
    Without a target pose (not in ALFRED's data, but possible in converted logs) only the visibility part
    applies; without a next object, the class test of `subgoal_satisfied`.
    """
    target = goto_object(world, subgoals, k)
    if target is None:
        return subgoal_satisfied(world, subgoals[k])
    if not bool(world.view().visible[target.idx]):
        return False
    goal = goto_target_pose(subgoals[k])
    if goal is None:
        return True
    # breadth-first over at most GOTO_REACH - 1 navigation actions: ALFRED's "distance < min_reach_distance"
    want = AgentPose(*goal)
    frontier, seen = [world.pose], {world.pose}
    for _ in range(GOTO_REACH):
        if want in frontier:
            return True
        frontier = [q for p in frontier for _, q in successors(p, world.scene.navigable) if q not in seen]
        seen.update(frontier)
    return False


def subgoal_satisfied(world: World, sg: Subgoal) -> bool:
    """Whether the state that subgoal `sg` is meant to reach holds now.

    GotoLocation: an instance of the target class is visible (and so within reach) from the current pose;
    PickupObject: holding an object of the class; PutObject: such an object is in such a receptacle (not
    held); CleanObject/HeatObject/CoolObject: such an object is cleaned/heated/cooled; SliceObject: the
    class has been sliced; ToggleObject: an instance of the class is on.
    """
    cls, rec = subgoal_classes(sg)
    a = sg.action
    if a == "GotoLocation":
        view = world.view()
        return any(o.cls == cls and view.visible[o.idx] for o in world.objects)
    if a == "PickupObject":
        held = world.held_object()
        return held is not None and held.cls == cls
    if a == "PutObject":
        assert rec is not None
        return any(
            o.cls == cls
            and o.parent is not None
            and world.objects[o.parent].cls == rec
            and not _in_hand(world, o)
            for o in world.objects
        )
    flag = {"CleanObject": "clean", "HeatObject": "hot", "CoolObject": "cold"}.get(a)
    if flag is not None:
        # args name the whole object ('apple') even when its slice is the one heated
        return any(
            o.cls in (cls, cls + "Sliced") and getattr(o, flag) and not o.removed for o in world.objects
        )
    if a == "SliceObject":
        return any(o.cls == cls and o.is_sliced for o in world.objects)
    if a == "ToggleObject":
        return any(o.cls == cls and o.is_on for o in world.objects)
    if a == "NoOp":
        return True
    raise ValueError(f"unknown subgoal action {a!r}")


def _in_hand(world: World, o: Obj) -> bool:
    return world.held == o.idx or _held_inside(world, o)


def first_step_of_subgoal(traj: Trajectory, k: int) -> int:
    """Index of the first low-level action of subgoal k (pass it as reset(options={"expert_steps": ...}) to
    start the online subtask evaluation of subgoal k from the expert's state)."""
    for i, a in enumerate(traj.low_actions):
        if a.high_idx == k:
            return i
    raise ValueError(f"trajectory {traj.task_id} has no subgoal {k}")
