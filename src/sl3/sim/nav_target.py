"""The planner the paper's (SL)^3+planner means (§4: navigation "executed by a planner with ground-truth
environment information"): go to where the NEXT plan step can be carried out, as ALFRED's experts do.

ALFRED's experts end each GotoLocation leg at a pose from which the next subgoal's object can be acted on.
`plan_to_target` does the same with the ground-truth map and the current object positions only (never an
episode's expert actions or its planner target poses):

1. the object acted on: the next step's receptacle for PutObject, the appliance for Heat (Microwave), Cool
   (Fridge) and Clean (SinkBasin, with a Faucet in view), else its object. The instances of that class
   are tried in tiers (`candidate_tiers`): those inside/on the step's receptacle class first (for a
   pickup: the place the GotoLocation step names, "go to the counter" then "pick up the apple"; for a
   put: where the plan put the receptacle; for a clean: a basin a faucet serves), then the others not
   hidden in a closed container, then the hidden ones, and for a pickup last those the plan has already
   put somewhere (a second pickup is for another one);
2. the goal poses: the object is in view (sl3.sim.geometry) at an expert-like horizontal distance, bearing
   and elevation (the bands below), and the step's first interaction is legal there by the world's own
   rules (`World.check`: PickupObject / PutObject / ToggleObjectOn / SliceObject on that instance, or
   OpenObject on the closed container it is in or is);
3. among them, the pose minimising deviation from the experts' medians + STEP_WEIGHT x its path length
   (BFS over cell and rotation, then the tilt), i.e. the expert-like pose, not the band's nearest edge;
   when no pose in the bands is legal, the legal pose nearest the bands; when none is legal, None.

The bands are train's expert figures, measured by `benchmarks/expert_nav_poses.py --split train` (all 6,574
trajectories, 21,042 legs; docs/evaluation.md): horizontal distance to the acted-on object's nearest
in-view point q05 0.40 m, median 0.675, q95 1.12 (pickupables 0.39 / 0.65 / 1.02, static receptacles
0.41 / 0.72 / 1.18); |bearing| median 7.7 deg, q95 32.7; elevation (positive = below the view centre)
q05 -12.0, median -0.05, q95 15.4: the experts tilt the camera so that the object sits at the centre of
the view (horizon 45 or 60 on 85% of legs, as the object is below the camera).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from sl3.alfred.constants import HORIZON_MAX, HORIZON_MIN, HORIZON_STEP
from sl3.sim.actions import Act
from sl3.sim.effects import nearest
from sl3.sim.geometry import EPS, AgentPose, in_view, project
from sl3.sim.planner import successors
from sl3.sim.state import Obj
from sl3.sim.world import World

# train's expert leg ends (benchmarks/expert_nav_poses.py, figures in the module docstring): about the
# central 90% of each measure
DIST_BAND = (0.40, 1.20)  # metres; q05 of all legs, q95 of the static receptacles'
BEARING_MAX = 33.0  # |bearing| q95, degrees
ELEVATION_BAND = (-12.0, 16.0)  # q05, q95, degrees
DIST_MEDIAN = 0.67  # train: 0.675 (0.671 on the evenly spaced 1,500-trajectory sample the constants were set on)
# an expert-like pose is scored by its deviation from the medians in units of the bands' half widths
_SCALE = (0.4, 20.0, 14.0)  # distance (m), bearing (deg), elevation (deg)
# what one navigation action is worth in deviation units: 0.2 spreads the reached poses as the experts'
# (valid_seen rung, benchmarks/gold_rung.py: median distance 0.76 m, |bearing| 5.0, elevation 0.6, horizon
# 45/60 on 84% of legs; train experts 0.675 m, 7.7, -0.05, 85%); 0 piles them at the medians (0.72 m, 3.8)
# and a pure shortest path at the band's far edge (1.08 m, 21.3, horizon 30 on 64%), same success +-1 episode
STEP_WEIGHT = 0.2

# the appliance a state-change step is done with (ALFRED's Heat/Cool/Clean subgoals)
APPLIANCE = {"HeatObject": "Microwave", "CoolObject": "Fridge", "CleanObject": "SinkBasin"}
_HORIZONS = tuple(range(HORIZON_MIN, HORIZON_MAX + 1, HORIZON_STEP))
_MOVES = ("MoveAhead", "RotateLeft", "RotateRight")


@dataclass(frozen=True)
class NavTarget:
    """What the next plan step acts on, at class level.

    kind: the next step's subgoal type (a high_pddl action: PickupObject, PutObject, HeatObject, ...), or
    None when unknown (then the planner goes to see `object_class` itself at an expert-like pose);
    object_class: the object the step names; receptacle_class: where the step puts it (PutObject), or
    where the object is to be found (a pickup after "go to the X": X); avoid_class: where the plan has
    already put an object of this class (a second pickup is for another one, ALFRED's pick_two);
    receptacle_in: for a put, where the plan has put the receptacle ("put the pot on the counter", later
    "put the apple in the pot": that pot); holding_class: what the plan last put into an object of this
    class ("put the tomato slice in the pan", "pick up the pan": the pan holding it).
    """

    kind: str | None
    object_class: str
    receptacle_class: str | None = None
    avoid_class: str | None = None  # instances inside/on this class come last (already placed there)
    receptacle_in: str | None = None  # PutObject: a receptacle inside/on this class first (placed there)
    holding_class: str | None = None  # instances holding an object of this class first (put in there)

    @property
    def acted_class(self) -> str:
        """The class of the object the step's first interaction is on."""
        if self.kind == "PutObject" and self.receptacle_class:
            return self.receptacle_class
        return APPLIANCE.get(self.kind or "", self.object_class)


# ------------------------------------------------------------------------------------------ instances
def candidate_tiers(world: World, target: NavTarget) -> list[list[Obj]]:
    """The instances the step may act on, in tiers tried in order (module docstring, point 1)."""
    cls = target.acted_class
    objs = [o for o in world.objects if o.cls == cls and not o.removed and o.idx != world.held]
    if target.kind == "CleanObject":
        # the basin a faucet serves (ALFRED cleans the contents of the basin nearest the faucet turned on)
        served = [o for o in objs if served_basin(world, o)]
        return [t for t in (served, [o for o in objs if o not in served]) if t]
    if target.kind in ("PutObject", *APPLIANCE):
        first = [o for o in objs if _inside(world, o, target.receptacle_in)]
        rest = [o for o in objs if o not in first and _shut_container(world, o) is None]
        return [t for t in (first, rest, [o for o in objs if o not in first and o not in rest]) if t]
    placed = [o for o in objs if _inside(world, o, target.avoid_class)]
    objs = [o for o in objs if o not in placed]
    inside = [o for o in objs if holds(world, o, target.holding_class)]
    inside += [o for o in objs if o not in inside and _inside(world, o, target.receptacle_class)]
    # an instance in a closed container needs an OpenObject the step may not start with: such instances
    # come last (ALFRED's experts open a container only where the step's place names it)
    rest = [o for o in objs if o not in inside and _shut_container(world, o) is None]
    hidden = [o for o in objs if o not in inside and o not in rest]
    return [t for t in (inside, rest, hidden, placed) if t]


def _inside(world: World, o: Obj, cls: str | None) -> bool:
    return cls is not None and any(a.cls == cls for a in world.ancestors(o))


def holds(world: World, o: Obj, cls: str | None) -> bool:
    """Whether o contains (at any depth) an object of class cls."""
    stack = list(o.contents)
    while cls is not None and stack:
        c = world.objects[stack.pop()]
        if c.cls == cls and not c.removed:
            return True
        stack.extend(c.contents)
    return False


def served_basin(world: World, basin: Obj) -> bool:
    """Whether some faucet's nearest basin is this one (sl3.sim.effects.nearest, as cleaning uses it)."""
    faucet = nearest(world, "Faucet", basin)
    return faucet is not None and nearest(world, basin.cls, faucet) is basin


def _shut_container(world: World, o: Obj) -> Obj | None:
    """The innermost closed container hiding o, if any (the expert opens it before acting)."""
    for a in world.ancestors(o):
        if a.shut:
            return a
    return None


def interaction_legal(world: World, target: NavTarget, o: Obj, pose: AgentPose) -> bool:
    """Whether the step's first interaction on instance o is legal from pose by the world's rules.

    The hand is what it is now: a pickup while holding something, a slice without a knife or a put with
    an empty hand cannot be legal, so for those the object's visibility is what is tested (the rules'
    own visibility precondition, through OpenObject / PickupObject on it)."""

    def ok(act: Act, allowed: Iterable[str] = ()) -> bool:
        reason = world.check(act, pose)[0]
        return reason == "" or any(reason.startswith(a) for a in allowed)

    held = world.held_object()
    box = _shut_container(world, o)
    if box is not None:  # open it first; o must then be in view from the same pose
        return ok(Act("OpenObject", box.object_id)) and _in_view_geometrically(world, o, pose)
    if target.kind == "CleanObject":
        faucet = any(f.cls == "Faucet" and ok(Act("ToggleObjectOn", f.object_id), (f"{f.object_id} is already on",))
                     for f in world.objects)  # fmt: skip
        if not faucet:
            return False
    if o.static or target.kind in ("PutObject", *APPLIANCE):
        if o.shut:
            return ok(Act("OpenObject", o.object_id))
        if held is not None and target.kind in ("PutObject", "CleanObject", "HeatObject", "CoolObject"):
            return ok(Act("PutObject", held.object_id, o.object_id))
        if o.toggleable:
            return ok(Act("ToggleObjectOff" if o.is_on else "ToggleObjectOn", o.object_id))
        if o.openable:
            return ok(Act("CloseObject" if o.is_open else "OpenObject", o.object_id))
        return bool(world.view(pose).visible[o.idx])
    if target.kind == "SliceObject":
        return ok(Act("SliceObject", o.object_id), ("slicing needs a knife in hand",))
    if target.kind == "ToggleObject" and o.toggleable:
        return ok(Act("ToggleObjectOff" if o.is_on else "ToggleObjectOn", o.object_id))
    return ok(Act("PickupObject", o.object_id), ("hand is not empty", f"{o.cls} is not pickupable"))


def _in_view_geometrically(world: World, o: Obj, pose: AgentPose) -> bool:
    """Some visibility point of o is in the field of view (ignoring what hides it)."""
    return bool(np.any(in_view(*project(world.points_of(o), world.camera(pose), pose), world.vis_dist)))


# ------------------------------------------------------------------------------------------ search
State = tuple[int, int, int]  # (ix, iz, rotation)


def reachable(world: World, start: AgentPose) -> tuple[dict[State, tuple[State | None, str]], dict[State, int]]:
    """BFS over (cell, rotation) with MoveAhead / RotateLeft / RotateRight (the tilt is independent of
    them, so a pose's distance is this one plus |horizon change| / 15): state -> (parent, action) and
    state -> number of actions from the start."""
    nav = world.scene.navigable
    s0 = (start.ix, start.iz, start.rotation)
    parent: dict[State, tuple[State | None, str]] = {s0: (None, "")}
    q: deque[tuple[int, State]] = deque([(0, s0)])
    dist = {s0: 0}
    while q:
        d, s = q.popleft()
        for a, p in successors(AgentPose(s[0], s[1], s[2], 0), nav):
            if a not in _MOVES:
                continue
            t = (p.ix, p.iz, p.rotation)
            if t not in parent:
                parent[t] = (s, a)
                dist[t] = d + 1
                q.append((d + 1, t))
    return parent, dist


def _path(parent: dict[State, tuple[State | None, str]], state: State, h0: int, h: int) -> list[str]:
    acts: list[str] = []
    cur = state
    while parent[cur][0] is not None:
        prev, a = parent[cur]
        acts.append(a)
        cur = prev
    acts.reverse()
    tilt = "LookDown" if h > h0 else "LookUp"
    return acts + [tilt] * (abs(h - h0) // HORIZON_STEP)


@dataclass(frozen=True)
class _Pose:
    cost: int  # navigation actions from the start
    deviation: float  # distance from the experts' medians (in band units)
    in_band: bool
    state: State
    horizon: int
    obj: int


def _poses_for(world: World, o: Obj, dist: dict[State, int], h0: int) -> list[_Pose]:
    """Every reachable pose from which some point of o is in view, with its cost and expert-likeness
    (geometry of o's nearest in-view point, as World.view measures it)."""
    pts = world.points_of(o)
    out: list[_Pose] = []
    cam_y = world.agent_y + world.cam_offset
    states = [s for s in dist if min(np.hypot(pts[:, 0] - s[0] * 0.25, pts[:, 2] - s[1] * 0.25)) <= world.vis_dist + EPS]
    for s in states:
        base = AgentPose(s[0], s[1], s[2], 0)
        cam = np.array([base.x, cam_y, base.z])
        hd, bearing, elev0 = project(pts, cam, base)
        for h in _HORIZONS:
            elev = elev0 - h
            inview = in_view(hd, bearing, elev, world.vis_dist)
            if not inview.any():
                continue
            k = int(np.argmin(np.where(inview, hd, np.inf)))
            d, b, e = float(hd[k]), float(bearing[k]), float(elev[k])
            band = (DIST_BAND[0] <= d <= DIST_BAND[1] and abs(b) <= BEARING_MAX
                    and ELEVATION_BAND[0] <= e <= ELEVATION_BAND[1])  # fmt: skip
            dev = abs(d - DIST_MEDIAN) / _SCALE[0] + abs(b) / _SCALE[1] + abs(e) / _SCALE[2]
            out.append(_Pose(dist[s] + abs(h - h0) // HORIZON_STEP, dev, band, s, h, o.idx))
    return out


def plan_to_target(world: World, target: NavTarget, start: AgentPose | None = None,
                   then: NavTarget | None = None, max_checks: int = 400) -> list[str] | None:
    """Navigation actions to an expert-like pose from which the next step's first interaction is legal
    (module docstring), or None when no reachable pose allows it.

    then: the step after the next one when no navigation step comes between them (ALFRED's "slice the
    tomato" then "put the knife in the bin", done from one pose): a pose where its interaction is legal
    too is preferred (with the hand as it is now), else the next step's alone counts."""
    start = start or world.pose
    parent, dist = reachable(world, start)
    if then is not None:
        both = _search(world, target, start, parent, dist, max_checks, then)
        if both is not None:
            return both
    return _search(world, target, start, parent, dist, max_checks, None)


def _search(world: World, target: NavTarget, start: AgentPose, parent: dict[State, tuple[State | None, str]],
            dist: dict[State, int], max_checks: int, then: NavTarget | None) -> list[str] | None:
    then_objs = [o for tier in candidate_tiers(world, then) for o in tier] if then is not None else []
    for tier in candidate_tiers(world, target):
        poses = [p for o in tier for p in _poses_for(world, o, dist, start.horizon)]
        # shortest first among the expert-like poses, then the others nearest the experts' figures
        ordered = sorted((p for p in poses if p.in_band), key=lambda p: (p.deviation + STEP_WEIGHT * p.cost, p.cost))
        ordered += sorted((p for p in poses if not p.in_band), key=lambda p: (p.deviation, p.cost))
        for p in ordered[:max_checks]:
            pose = AgentPose(p.state[0], p.state[1], p.state[2], p.horizon)
            if not interaction_legal(world, target, world.objects[p.obj], pose):
                continue
            if then is None or any(interaction_legal(world, then, o, pose) for o in then_objs):
                return _path(parent, p.state, start.horizon, p.horizon)
    return None


def placed_in(puts: Sequence[tuple[str, str]], cls: str) -> str | None:
    """The receptacle class of the plan's last put of an object of class cls ((object, receptacle) pairs
    in plan order), or None."""
    for obj, rec in reversed(puts):
        if obj == cls:
            return rec
    return None


def make_target(kind: str | None, object_class: str, place: str | None = None,
                puts: Sequence[tuple[str, str]] = ()) -> NavTarget:
    """The target of a step of `kind` on `object_class`: `place` is the receptacle for PutObject, else
    where the object is to be found (the class the navigation step names, when it is not the object
    itself). `puts` are the plan's earlier puts: a pickup avoids the instances already put somewhere (it is
    for another one), any other step prefers them where no place is named ("slice the apple" after "put
    the apple in the pot": that apple)."""
    if place == object_class:
        place = None
    if kind == "PutObject":
        return NavTarget(kind, object_class, place, receptacle_in=placed_in(puts, place) if place else None)
    before = placed_in(puts, object_class)
    inside = next((obj for obj, rec in reversed(puts) if rec == object_class), None)
    if kind == "PickupObject":
        return NavTarget(kind, object_class, place, avoid_class=before, holding_class=inside)
    return NavTarget(kind, object_class, place or before, holding_class=inside)
