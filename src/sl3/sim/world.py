"""A symbolic ALFRED simulator (docs/design.md §3): one episode's world state and its 12 low-level actions.

`World` holds the state (agent pose, objects, containment, object states) and answers what the camera
sees; what the actions do is the rule table of sl3.sim.rules (preconditions) and sl3.sim.effects
(effects), dispatched by `check`/`apply`. AI2-THOR itself cannot run here, so the world is rebuilt from
the data (sl3.sim.scene, sl3.sim.populate). The gymnasium Env is sl3.sim.env.AlfredEnv
(`gymnasium.make("sl3/ALFRED-v0")`).

Geometry (sl3.sim.geometry): an object is visible when one of its visibility points is in view and no
closed container it is inside hides it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sl3.alfred.constants import (
    CAMERA_HEIGHT_OFFSET,
    GRID,
    HALF_FOV,
    HEADINGS,
    HORIZON_MAX,
    HORIZON_MIN,
    HORIZON_STEP,
    VISIBILITY_DISTANCE,
)
from sl3.alfred.language import object_class
from sl3.alfred.records import Trajectory
from sl3.sim.actions import Act, to_act
from sl3.sim.geometry import AgentPose, View, camera_position, in_view, project
from sl3.sim.populate import populate
from sl3.sim.rules import RULES
from sl3.sim.scene import FloorPlanScene, grid_index, parse_object_id
from sl3.sim.state import Obj, ObjectKinds

# Names callers imported from this module before the split (the environment is sl3.sim.env.AlfredEnv).
__all__ = [
    "GRID",
    "HALF_FOV",
    "HEADINGS",
    "HORIZON_MAX",
    "HORIZON_MIN",
    "HORIZON_STEP",
    "Act",
    "AgentPose",
    "Obj",
    "View",
    "World",
    "to_act",
]



class World:
    """The state of one episode and the semantics of ALFRED's 12 low-level actions."""

    def __init__(self, scene: FloorPlanScene, traj: Trajectory, constants: Mapping[str, Any],
                 object_memory: bool = False) -> None:
        """``object_memory``: the observation also lists the objects the agent has seen earlier in the
        episode and no longer sees (`sl3.sim.observation`, "Object memory"); `seen` records them."""
        self.scene = scene
        self.traj = traj
        self.vis_dist = float(constants.get("VISIBILITY_DISTANCE", VISIBILITY_DISTANCE))
        self.cam_offset = float(constants.get("CAMERA_HEIGHT_OFFSET", CAMERA_HEIGHT_OFFSET))
        self.kinds = ObjectKinds.of(constants["VAL_RECEPTACLE_OBJECTS"])
        self.accepts: dict[str, frozenset[str]] = self.kinds.accepts
        self.objects: list[Obj] = []
        self.by_id: dict[str, int] = {}
        self.held: int | None = None
        p = traj.scene.init_pose
        self.agent_y = float(p.y)
        self.pose = AgentPose(grid_index(p.x), grid_index(p.z), round(p.rotation) % 360, round(p.horizon))
        populate(self)
        self._view: View | None = None
        self.object_memory = object_memory
        self.seen: set[int] = set()  # indices of the objects the observation has listed so far (object memory)
        if object_memory:
            self.remember()

    # ---------------------------------------------------------------------------------------- the state
    def add_object(
        self, object_id: str, cls: str, static: bool, pos: Sequence[float], points: np.ndarray | None
    ) -> Obj:
        """Append an object (its visibility points count once `rebuild_points` runs)."""
        o = Obj(
            idx=len(self.objects),
            object_id=object_id,
            cls=cls,
            static=static,
            pos=np.asarray(pos, dtype=np.float64).copy(),
            points=np.asarray(points if points is not None else [pos], dtype=np.float64).copy(),
            kind=self.kinds[cls],
        )
        self.objects.append(o)
        self.by_id[object_id] = o.idx
        return o

    def rebuild_points(self) -> None:
        """Gather every object's visibility points into one (P, 3) array for the view computation."""
        pts, owner = [], []
        for o in self.objects:
            pts.append(o.points)
            owner.extend([o.idx] * len(o.points))
        self._pts = np.concatenate(pts, axis=0)
        self._owner = np.asarray(owner, dtype=np.int64)
        self._starts = np.searchsorted(self._owner, np.arange(len(self.objects)))
        self._pt_slices = [(int(self._starts[i]), len(o.points)) for i, o in enumerate(self.objects)]
        self._view = None

    def points_of(self, o: Obj) -> np.ndarray:
        """o's visibility points (M, 3), as the view computation holds them."""
        s, n = self._pt_slices[o.idx]
        return self._pts[s : s + n]

    def move_object(self, o: Obj, pos: np.ndarray) -> None:
        """Move o and everything inside it to pos."""
        stack = [o.idx]
        while stack:
            k = stack.pop()
            ob = self.objects[k]
            ob.pos = np.asarray(pos, dtype=np.float64).copy()
            if not ob.static:
                ob.points = ob.pos[None, :].copy()
                s, _ = self._pt_slices[k]
                self._pts[s] = ob.pos
            stack.extend(ob.contents)
        self._view = None

    def detach(self, o: Obj) -> None:
        """Take o out of its receptacle."""
        if o.parent is not None:
            self.objects[o.parent].contents.remove(o.idx)
            o.parent = None

    def attach(self, o: Obj, r: Obj) -> None:
        """Put o inside r (o must be detached)."""
        o.parent = r.idx
        r.contents.append(o.idx)

    # ------------------------------------------------------------------------------------------ viewing
    def camera(self, pose: AgentPose | None = None) -> np.ndarray:
        return camera_position(pose or self.pose, self.agent_y, self.cam_offset)

    def hidden(self, o: Obj) -> bool:
        """Removed, held (or inside what is held), or inside a closed container."""
        if o.removed:
            return True
        k: int | None = o.idx
        while k is not None:
            ob = self.objects[k]
            if k == self.held:
                return True
            if k != o.idx and ob.shut:
                return True
            k = ob.parent
        return False

    def view(self, pose: AgentPose | None = None) -> View:
        """What the camera sees from `pose` (default: the agent's, cached until the state changes)."""
        if pose is None and self._view is not None:
            return self._view
        p = pose or self.pose
        hd, bearing, elev = project(self._pts, self.camera(p), p)
        inview = in_view(hd, bearing, elev, self.vis_dist)
        # nearest in-view point per object (or the nearest point): owners are contiguous, so the first entry
        # of each owner's block in (owner, key) order is its argmin
        key = np.where(inview, hd, hd + 1e3)
        order = np.lexsort((key, self._owner))
        best = order[self._starts]
        vis = key[best] < 1e3
        for i in np.flatnonzero(vis):
            if self.hidden(self.objects[i]):
                vis[i] = False
        v = View(vis, hd[best], bearing[best], elev[best])
        if pose is None:
            self._view = v
        return v

    def visible_objects(self, pose: AgentPose | None = None) -> list[Obj]:
        v = self.view(pose)
        return [self.objects[i] for i in np.flatnonzero(v.visible)]

    # ------------------------------------------------------------------------------------------ resolving
    def resolve(
        self, ref: str | None, pose: AgentPose | None = None, prefer_held: bool = False
    ) -> Obj | None:
        """An objectId (exact, or an expert id matched to the nearest object of its class) or a class name
        (the nearest visible instance; the held object when prefer_held and it is of that class)."""
        if not ref:
            return None
        if ref in self.by_id:
            return self.objects[self.by_id[ref]]
        if "|" in ref:
            cls = object_class(ref)
            try:
                _, pos = parse_object_id(ref)
            except (ValueError, IndexError):
                return None
            suffix = ref.split("|")[4] if len(ref.split("|")) > 4 else None
            cands = [
                o for o in self.objects
                if o.cls == cls and not o.removed and (suffix is None or o.object_id.endswith("|" + suffix))
            ]  # fmt: skip
            if not cands:
                return None
            o = min(cands, key=lambda o: float(np.sum((_origin_of_id(o) - np.asarray(pos)) ** 2)))
            if float(np.sum((_origin_of_id(o) - np.asarray(pos)) ** 2)) > 0.05**2:
                return None
            self.by_id[ref] = o.idx  # remember the alias
            return o
        if prefer_held and self.held is not None and self.objects[self.held].cls == ref:
            return self.objects[self.held]
        v = self.view(pose)
        cands = [i for i in np.flatnonzero(v.visible) if self.objects[i].cls == ref]
        if not cands:
            return None
        return self.objects[min(cands, key=lambda i: float(v.dist[i]))]

    # ------------------------------------------------------------------------------------------ acting
    def check(self, act: Act, pose: AgentPose | None = None) -> tuple[str, Obj | None, Obj | None]:
        """Why `act` would fail from `pose` (default: the agent's) ('' if it would succeed), and the objects
        it acts on: the first failing precondition of its rule (sl3.sim.rules.RULES)."""
        rule = RULES.get(act.action)
        if rule is None:
            return f"unknown action {act.action!r}", None, None
        reason, at = rule.attempt(self, act, pose)
        return reason, at.o, at.r

    def apply(self, act: Act) -> tuple[bool, str, Obj | None, Obj | None]:
        """Execute act: (success, reason, object, receptacle). A failed action changes nothing."""
        rule = RULES.get(act.action)
        if rule is None:
            return False, f"unknown action {act.action!r}", None, None
        reason, at = rule.attempt(self, act)
        if reason:
            return False, reason, at.o, at.r
        rule.apply(self, at)
        self._view = None
        if self.object_memory:
            self.remember()
        return True, "", at.o, at.r

    def remember(self) -> None:
        """Add what the observation lists now (in view, and far ahead) to `seen`: the agent's memory of the
        episode, updated after every action that changes the state (a refused one changes nothing)."""
        from sl3.sim.observation import far_order, visible_order  # the observation builds on the world

        near = visible_order(self)
        self.seen.update(near)
        self.seen.update(far_order(self, len(near)))

    # ------------------------------------------------------------------------------------------ queries
    def ancestors(self, o: Obj) -> list[Obj]:
        out, k = [], o.parent
        while k is not None:
            out.append(self.objects[k])
            k = self.objects[k].parent
        return out

    def held_object(self) -> Obj | None:
        return self.objects[self.held] if self.held is not None else None


def _origin_of_id(o: Obj) -> np.ndarray:
    """The position encoded in an object's id (for matching expert ids); falls back to its position."""
    try:
        return np.asarray(parse_object_id(o.object_id.split("_dup")[0])[1])
    except (ValueError, IndexError):
        return o.pos
