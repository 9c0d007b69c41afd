"""ALFRED's 12 low-level actions as a table of rules: preconditions and effects per action.

`RULES[action]` is a `Rule`: its preconditions are checked in order and the first that fails gives the
reason the action fails (a failed action changes nothing, as in AI2-THOR); when all hold, its effects
(sl3.sim.effects) run in order. A precondition is a `Require` (a test and the reason if it fails) or a
`Find` (it names what the action acts on: the object `o` or the receptacle `r`, kept for the later steps
and reported with the outcome). What an object can do (openable, toggleable, sliceable, which receptacle
takes what) is asked of the object (sl3.sim.state), so no rule names a class.

The preconditions follow AI2-THOR 2.1 as ALFRED's experts meet it: interactions need the object in view
(sl3.sim.geometry), PutObject needs the object in hand and an open receptacle that takes it
(VAL_RECEPTACLE_OBJECTS, plus knives in KNIFE_RECEPTACLES), SliceObject needs a knife in hand.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import TYPE_CHECKING

from sl3.alfred.constants import HORIZON_MAX, HORIZON_MIN
from sl3.sim import effects as fx
from sl3.sim.geometry import AgentPose, View, step_pose

if TYPE_CHECKING:
    from sl3.sim.actions import Act
    from sl3.sim.state import Obj
    from sl3.sim.world import World


@dataclass(slots=True)
class Attempt:
    """One action being checked: the world, the action, the pose it is checked from (None = the agent's own,
    whose view the world caches) and the objects the preconditions found."""

    world: World
    act: Act
    pose: AgentPose | None
    o: Obj | None = None
    r: Obj | None = None
    _view: View | None = None

    @property
    def at(self) -> AgentPose:
        return self.pose or self.world.pose

    @property
    def view(self) -> View:
        if self._view is None:
            self._view = self.world.view(self.pose)
        return self._view

    @property
    def held(self) -> Obj | None:
        return self.world.held_object()

    @property
    def obj(self) -> Obj:
        """The object found by an earlier `Find("o", ...)`."""
        assert self.o is not None, "a Find('o', ...) precondition must come first"
        return self.o

    @property
    def rec(self) -> Obj:
        """The receptacle found by an earlier `Find("r", ...)`."""
        assert self.r is not None, "a Find('r', ...) precondition must come first"
        return self.r


@dataclass(frozen=True)
class Require:
    """A precondition: `holds(attempt)` must be true, else the action fails with `reason`, formatted with the
    attempt's act, o, r and held (e.g. "{o.object_id} is not visible")."""

    holds: Callable[[Attempt], object]
    reason: str


@dataclass(frozen=True)
class Find:
    """A precondition that names what the action acts on: `find(attempt)` must return an object, which the
    attempt keeps as `slot` ("o" or "r"); else the action fails with `reason`."""

    slot: str
    find: Callable[[Attempt], Obj | None]
    reason: str


Effect = Callable[["World", Attempt], None]


@dataclass(frozen=True)
class Rule:
    """One action: preconditions in order (the first failing one gives the reason), effects in order."""

    preconditions: tuple[Require | Find, ...]
    effects: tuple[Effect, ...]

    def attempt(self, world: World, act: Act, pose: AgentPose | None = None) -> tuple[str, Attempt]:
        """('' or the reason it fails, the attempt with what it found) for `act` from `pose`."""
        at = Attempt(world, act, pose)
        for step in self.preconditions:
            if isinstance(step, Find):
                found = step.find(at)
                setattr(at, step.slot, found)
                ok = found is not None
            else:
                ok = bool(step.holds(at))
            if not ok:
                return step.reason.format(act=at.act, o=at.o, r=at.r, held=at.held), at
        return "", at

    def apply(self, world: World, at: Attempt) -> None:
        for effect in self.effects:
            effect(world, at)


# ------------------------------------------------------------------------------------------ navigation
# Preconditions of the navigation actions on the pose they lead to (sl3.sim.geometry.step_pose) and the
# navigation graph; shared with the planner, which walks the same graph.
NavigationTest = Callable[[AgentPose, Collection[tuple[int, int]]], bool]
NAVIGATION_PRECONDITIONS: dict[str, tuple[tuple[NavigationTest, str], ...]] = {
    "MoveAhead": ((lambda q, nav: (q.ix, q.iz) in nav, "blocked: the point 0.25 m ahead is not navigable"),),
    "RotateLeft": (),
    "RotateRight": (),
    "LookUp": ((lambda q, nav: q.horizon >= HORIZON_MIN, "horizon already at its upper bound"),),
    "LookDown": ((lambda q, nav: q.horizon <= HORIZON_MAX, "horizon already at its lower bound"),),
}


def navigation_failure(action: str, pose: AgentPose, navigable: Collection[tuple[int, int]]) -> str:
    """Why navigation action `action` fails from `pose` ('' when it succeeds)."""
    q = step_pose(pose, action)
    for test, reason in NAVIGATION_PRECONDITIONS[action]:
        if not test(q, navigable):
            return reason
    return ""


def _navigation_rule(action: str) -> Rule:
    pre = tuple(
        Require(lambda at, t=test: t(step_pose(at.at, at.act.action), at.world.scene.navigable), reason)
        for test, reason in NAVIGATION_PRECONDITIONS[action]
    )
    return Rule(pre, (fx.navigate,))


# ----------------------------------------------------------------------------------------- interaction
def _held_named(at: Attempt) -> Obj | None:
    """The held object, when the action's object reference names it (a class name prefers the held one)."""
    o = at.world.resolve(at.act.object, at.pose, prefer_held=True)
    return o if o is not None and o.idx == at.world.held else None


_NAMED = (Require(lambda at: at.act.object, "{act.action} needs an object"),)
# the object acted on exists and is in view
_SEEN = (
    Find("o", lambda at: at.world.resolve(at.act.object, at.pose), "no visible object {act.object}"),
    Require(lambda at: not at.obj.removed, "{o.object_id} no longer exists (sliced)"),
    Require(lambda at: at.view.visible[at.obj.idx], "{o.object_id} is not visible"),
)
_OPENABLE = Require(lambda at: at.obj.openable, "{o.cls} is not openable")
_TOGGLEABLE = Require(lambda at: at.obj.toggleable, "{o.cls} is not toggleable")

RULES: dict[str, Rule] = {
    **{a: _navigation_rule(a) for a in NAVIGATION_PRECONDITIONS},
    "PickupObject": Rule(
        _NAMED + _SEEN + (
            Require(lambda at: at.held is None, "hand is not empty"),
            Require(lambda at: not at.obj.static, "{o.cls} is not pickupable"),
        ),
        (fx.pick_up,),
    ),
    "PutObject": Rule(
        _NAMED + (
            Require(lambda at: at.held is not None, "not holding anything"),
            Find("o", _held_named, "not holding {act.object}"),
            Find("r", lambda at: at.world.resolve(at.act.receptacle, at.pose),
                 "no visible receptacle {act.receptacle}"),
            Require(lambda at: at.view.visible[at.rec.idx], "{r.object_id} is not visible"),
            Require(lambda at: at.rec.receptacle, "{r.cls} is not a receptacle"),
            Require(lambda at: not at.rec.shut, "{r.object_id} is closed"),
            Require(lambda at: at.rec.takes(at.obj.cls), "a {r.cls} does not accept a {held.cls}"),
        ),
        (fx.put_down, fx.put_contents),
    ),
    "OpenObject": Rule(
        _NAMED + _SEEN + (_OPENABLE, Require(lambda at: not at.obj.is_open, "{o.object_id} is already open")),
        (fx.set_open, fx.switch_contents),
    ),
    "CloseObject": Rule(
        _NAMED + _SEEN + (_OPENABLE, Require(lambda at: at.obj.is_open, "{o.object_id} is already closed")),
        (fx.set_closed, fx.switch_contents),
    ),
    "ToggleObjectOn": Rule(
        _NAMED + _SEEN + (_TOGGLEABLE, Require(lambda at: not at.obj.is_on, "{o.object_id} is already on")),
        (fx.switch_on, fx.switch_contents),
    ),
    "ToggleObjectOff": Rule(
        _NAMED + _SEEN + (_TOGGLEABLE, Require(lambda at: at.obj.is_on, "{o.object_id} is already off")),
        (fx.switch_off, fx.switch_contents),
    ),
    "SliceObject": Rule(
        _NAMED + _SEEN + (
            Require(lambda at: at.held is not None and at.held.kind.cuts, "slicing needs a knife in hand"),
            Require(lambda at: at.obj.sliceable, "{o.cls} is not sliceable"),
            Require(lambda at: not at.obj.is_sliced, "{o.object_id} is already sliced"),
        ),
        (fx.slice_up,),
    ),
}  # fmt: skip
