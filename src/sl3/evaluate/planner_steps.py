"""Navigation steps executed by the planner of paper §4 ("Find the X" / "Go to the X" with ground-truth
environment information), aimed at the plan's next step: the (SL)^3+planner variant's navigation, used by
the online protocols (sl3.evaluate.online) and the ladder (sl3.evaluate.ladder)."""

from __future__ import annotations

from typing import Any, Sequence


def planner_goto(env: Any, description: str, next_description: str | None = None,
                  plan: Sequence[str] = ()) -> tuple[bool, int]:
    """Execute a "Find the X" / "Go to the X" step with the planner of paper §4 (ground-truth map and
    object positions, sl3.sim.nav_target): it goes to an expert-like pose from which the NEXT step's
    first interaction is legal. The next step is read from `next_description` (its verb and the classes it
    names); `plan` (the steps so far) gives the earlier puts ("slice the apple" after "put the apple in the
    pot" means that apple). Without a parsable next step the planner goes to see an X at an expert-like
    pose; where no such pose is legal, to the first pose that sees an X (sl3.sim.planner.plan_to_object).
    Where no X holds the next step's object, the planner goes to one wherever it is.

    Returns (reached, actions the simulator refused)."""
    from sl3.sim.nav_target import make_target, plan_to_target
    from sl3.sim.planner import plan_to_object
    from sl3.alfred.skills import mentioned_objects, parse_skill

    skill = parse_skill(description)
    if skill is None or skill.object_class is None:
        return False, 0
    location = _present(env.world, skill.object_class)
    nxt = parse_skill(next_description) if next_description else None
    path = None
    if nxt is not None and nxt.object_class is not None and nxt.kind != "GotoLocation":
        # a put happens where the navigation step goes: free text often names the receptacle first ("open
        # the drawer and place the CD inside"), so the parsed classes' order cannot tell which is which
        obj = _present(env.world, nxt.object_class)
        if nxt.kind == "PutObject" and obj == location:
            named = [c for c in mentioned_objects(next_description or "") if c != location]
            obj = named[0] if named else obj
        path = plan_to_target(env.world, make_target(nxt.kind, obj, location, _plan_puts(plan)))
        if path is None and nxt.kind != "PutObject" and obj != location:
            # the step's object is not where the navigation step said (the goal text cannot tell where an
            # object lies): go where the map has one, as a planner with ground-truth positions would
            path = plan_to_target(env.world, make_target(nxt.kind, obj, None, _plan_puts(plan)))
    if path is None:  # no next step, or none of its classes can be acted on: see the X, as an expert would
        path = plan_to_target(env.world, make_target(None, location))
    if path is None:
        path = plan_to_object(env.world, location)
    if path is None:
        return False, 0
    for a in path:
        _, _, _, _, info = env.step(a)
        if not info["success"]:
            return False, 1
    return True, 0


def _present(world: Any, cls: str) -> str:
    """The class a step's object word means in this scene: "lamp" parses as DeskLamp, but where the room
    has only a FloorLamp that is the one (sl3.alfred.skills.OBJECT_GROUPS; the planner knows the map)."""
    from sl3.alfred.skills import object_alternatives

    classes = {o.cls for o in world.objects if not o.removed}
    return next((c for c in object_alternatives(cls) if c in classes), cls)


def _plan_puts(plan: Sequence[str]) -> list[tuple[str, str]]:
    """(object class, receptacle class) of the plan's "put the X in the Y" steps, in order."""
    from sl3.alfred.skills import mentioned_objects, parse_skill

    out = []
    for i, step in enumerate(plan):
        sk = parse_skill(step)
        if sk is None or sk.kind != "PutObject" or sk.object_class is None:
            continue
        # the receptacle: where the navigation step before it went, else the other class the step names
        before = parse_skill(plan[i - 1]) if i else None
        rec = before.object_class if before is not None and before.kind == "GotoLocation" else None
        rec = rec or next((c for c in mentioned_objects(step) if c != sk.object_class), None)
        if rec is not None and rec != sk.object_class:
            out.append((sk.object_class, rec))
    return out
