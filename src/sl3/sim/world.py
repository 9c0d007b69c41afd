"""A symbolic ALFRED simulator (DESIGN.md §3): the world state and its 12 low-level actions.

`World` holds one episode's state (agent pose, objects, containment, object states) and implements the
semantics of ALFRED's actions; `AlfredEnv` wraps it as a gymnasium Env. AI2-THOR itself cannot run here,
so the world is rebuilt from the data (sl3.sim.scene) and every rule below says where it comes from.

Geometry. Pose = grid position (ix, iz) (x = 0.25 * ix metres), rotation in {0, 90, 180, 270} degrees
(0 looks along +z, 90 along +x, as in AI2-THOR), horizon in {-30, ..., 60} (positive looks down). The
camera is at the agent's y + CAMERA_HEIGHT_OFFSET. A point is in view when its horizontal distance from
the camera is at most VISIBILITY_DISTANCE (1.5 m; AI2-THOR gathers candidates with a vertical capsule of
that radius, so the distance is horizontal), its bearing is within +-45 degrees of the heading and its
elevation within +-45 degrees of the horizon (a 90-degree field of view). An object is visible when one
of its visibility points is in view and no closed container it is inside hides it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from sl3.alfred.language import ACTIONS, INTERACTION_ACTIONS, ActionSpec, object_class
from sl3.alfred.records import LowAction, Trajectory
from sl3.sim.scene import (
    GRID,
    HIDING_CLASSES,
    OPENABLE_CLASSES,
    TOGGLEABLE_CLASSES,
    FloorPlanScene,
    SceneLibrary,
    format_object_id,
    grid_index,
    parse_object_id,
)
from sl3.errors import UsageError

HEADINGS: dict[int, tuple[int, int]] = {0: (0, 1), 90: (1, 0), 180: (0, -1), 270: (-1, 0)}
HORIZON_MIN, HORIZON_MAX, HORIZON_STEP = -30, 60, 15
HALF_FOV = 45.0
KNIFE_CLASSES = frozenset({"Knife", "ButterKnife"})
# Pieces SliceObject creates, named as ALFRED names them ('Apple|..|AppleSliced_1'); counts cover the
# largest piece index that ALFRED's experts use (Bread 8, Potato 8, Lettuce 7, Tomato 6, Apple 2).
SLICE_PIECES: dict[str, tuple[str, int]] = {
    "Apple": ("AppleSliced", 4), "Bread": ("BreadSliced", 10), "Lettuce": ("LettuceSliced", 8),
    "Potato": ("PotatoSliced", 9), "Tomato": ("TomatoSliced", 7), "Egg": ("EggCracked", 1),
}  # fmt: skip
# AI2-THOR's boxes and laptops start open: ALFRED's experts put things into boxes and close laptops
# without opening them first.
OPEN_AT_START = frozenset({"Box", "Laptop"})
# AI2-THOR lets a knife rest in any of these (ALFRED's experts put the knife away after slicing), although
# ALFRED's task-sampling table VAL_RECEPTACLE_OBJECTS does not list it.
KNIFE_RECEPTACLES = frozenset(
    {
        "Fridge",
        "Microwave",
        "GarbageCan",
        "Cabinet",
        "Drawer",
        "CounterTop",
        "DiningTable",
        "SinkBasin",
        "SideTable",
        "Shelf",
        "Pan",
        "Pot",
        "Plate",
        "Bowl",
        "StoveBurner",
    }
)
# How far (horizontal reach, below, above; metres) a movable receptacle's origin is from what it holds.
# A box's origin sits near its lid, 0.2 m above its contents.
MOVABLE_RECEPTACLE_SIZE: dict[str, tuple[float, float, float]] = {
    "": (0.12, 0.05, 0.3), "Box": (0.35, 0.4, 0.2), "Pot": (0.2, 0.1, 0.3), "Pan": (0.2, 0.1, 0.3),
    "Plate": (0.15, 0.05, 0.3), "Bowl": (0.15, 0.1, 0.3),
}  # fmt: skip
DIRTYABLE = frozenset({"Bowl", "Cup", "Mug", "Pan", "Plate", "Pot", "Cloth"})


@dataclass
class Obj:
    """One object of the episode. `points` (static objects) are fixed visibility points; a pickupable's
    single point is its current position."""

    idx: int
    object_id: str
    cls: str
    static: bool
    pos: np.ndarray  # (3,) origin (x, y, z)
    points: np.ndarray  # (M, 3)
    receptacle: bool = False
    openable: bool = False
    toggleable: bool = False
    sliceable: bool = False
    is_open: bool = False
    is_on: bool = False
    is_sliced: bool = False
    is_dirty: bool = False
    removed: bool = False  # a sliced original no longer exists in the world
    hot: bool = False
    cold: bool = False
    clean: bool = False
    parent: int | None = None
    contents: list[int] = field(default_factory=list)


@dataclass(frozen=True)
class AgentPose:
    ix: int
    iz: int
    rotation: int
    horizon: int

    @property
    def x(self) -> float:
        return self.ix * GRID

    @property
    def z(self) -> float:
        return self.iz * GRID


@dataclass
class View:
    """What the camera sees now: per object, visible flag and geometry of its nearest in-view point
    (or of its origin when not visible). Arrays of shape (N,)."""

    visible: np.ndarray  # bool
    dist: np.ndarray  # horizontal distance (m)
    bearing: np.ndarray  # degrees, positive = to the right of the heading
    elevation: np.ndarray  # degrees, positive = below the view centre


class World:
    """The state of one episode and the semantics of ALFRED's 12 low-level actions."""

    def __init__(self, scene: FloorPlanScene, traj: Trajectory, constants: Mapping[str, Any]) -> None:
        self.scene = scene
        self.traj = traj
        self.vis_dist = float(constants.get("VISIBILITY_DISTANCE", 1.5))
        self.cam_offset = float(constants.get("CAMERA_HEIGHT_OFFSET", 0.75))
        self.accepts: dict[str, frozenset[str]] = {
            k: frozenset(v) for k, v in constants["VAL_RECEPTACLE_OBJECTS"].items()
        }
        self.objects: list[Obj] = []
        self.by_id: dict[str, int] = {}
        self.held: int | None = None
        p = traj.scene.init_pose
        self.agent_y = float(p.y)
        self.pose = AgentPose(grid_index(p.x), grid_index(p.z), round(p.rotation) % 360, round(p.horizon))
        self._build()
        self._view: View | None = None

    # ------------------------------------------------------------------------------------------ building
    def _add(
        self, object_id: str, cls: str, static: bool, pos: Sequence[float], points: np.ndarray | None
    ) -> Obj:
        o = Obj(
            idx=len(self.objects),
            object_id=object_id,
            cls=cls,
            static=static,
            pos=np.asarray(pos, dtype=np.float64).copy(),
            points=np.asarray(points if points is not None else [pos], dtype=np.float64).copy(),
            receptacle=cls in self.accepts,
            openable=cls in OPENABLE_CLASSES,
            toggleable=cls in TOGGLEABLE_CLASSES,
            sliceable=cls in SLICE_PIECES,
        )
        self.objects.append(o)
        self.by_id[object_id] = o.idx
        return o

    def _build(self) -> None:
        t = self.traj
        for s in self.scene.statics.values():
            self._add(s.object_id, s.cls, True, s.position, s.points)
        # Names of pickupables: the objectIds this trajectory uses, matched to the nearest pose of the class
        # (AI2-THOR names an object by its position at scene load; the ids match poses to < 1 cm).
        named: dict[int, str] = {}
        poses = t.scene.object_poses
        by_cls: dict[str, list[int]] = {}
        for i, op in enumerate(poses):
            by_cls.setdefault(op.cls, []).append(i)
        for oid in _trajectory_ids(t):
            parts = oid.split("|")
            if len(parts) < 4:
                continue
            cls = parts[0]
            if cls not in by_cls or oid in named.values():
                continue
            _, pos = parse_object_id("|".join(parts[:4]))
            base = "|".join(parts[:4])
            if base in named.values():
                continue
            cand = [i for i in by_cls[cls] if i not in named]
            if not cand:
                continue
            j = min(
                cand,
                key=lambda i: (
                    (poses[i].x - pos[0]) ** 2 + (poses[i].y - pos[1]) ** 2 + (poses[i].z - pos[2]) ** 2
                ),
            )
            named[j] = base
        for i, op in enumerate(poses):
            oid = named.get(i) or format_object_id(op.cls, op.x, op.y, op.z)
            while oid in self.by_id:  # ALFRED duplicates some objects at the same spot
                oid += "_dup"
            self._add(oid, op.cls, False, (op.x, op.y, op.z), None)
        on_types = {ot.object_type for ot in t.scene.object_toggles if ot.is_on}
        for o in self.objects:
            o.is_on = o.cls in on_types
            o.is_open = o.cls in OPEN_AT_START
            o.is_dirty = t.scene.dirty_and_empty and o.cls in DIRTYABLE
        self._initial_containment()
        self._rebuild_points()

    def _initial_containment(self) -> None:
        """Each pickupable starts in the receptacle the planner names (coordinateReceptacleObjectId of the
        trajectory's own planner actions), else the nearest accepting receptacle below it (geometry +
        VAL_RECEPTACLE_OBJECTS)."""
        known: dict[int, int] = {}
        for h in self.traj.high_pddl:
            pa = h.planner_action
            oid, cr = pa.get("objectId"), pa.get("coordinateReceptacleObjectId")
            if h.action != "PickupObject" or not isinstance(oid, str) or not cr or oid not in self.by_id:
                continue
            o = self.objects[self.by_id[oid]]
            if o.static or o.idx in known:
                continue
            rcls, v = str(cr[0]), cr[1]
            rpos = np.array([float(v[0]) / 4, float(v[4]) / 4, float(v[2]) / 4])
            cands = [r for r in self.objects if r.cls == rcls and r.idx != o.idx]
            if cands:
                r = min(cands, key=lambda r: float(np.sum((r.pos - rpos) ** 2)))
                known[o.idx] = r.idx
        statics = [r for r in self.objects if r.static and r.receptacle]
        movables = [r for r in self.objects if not r.static and r.receptacle]
        if statics:
            spts = np.concatenate([r.points for r in statics])
            sown = np.concatenate([[k] * len(r.points) for k, r in enumerate(statics)])
            sy = np.array([r.pos[1] for r in statics])
        for o in self.objects:
            if o.static:
                continue
            r_idx = known.get(o.idx)
            if r_idx is None:
                r_idx = self._movable_parent(o, movables)
            if r_idx is None and statics:
                r_idx = self._static_parent(o, statics, spts, sown, sy)
            if r_idx is not None:
                self.objects[r_idx].contents.append(o.idx)
                o.parent = r_idx

    def _movable_parent(self, o: Obj, movables: list[Obj]) -> int | None:
        """A movable receptacle (bowl, box, pot, ...) holds what sits just above its origin."""
        best, best_d = None, 1e9
        for r in movables:
            if r.idx == o.idx or o.cls not in self.accepts[r.cls]:
                continue
            d = float(np.hypot(r.pos[0] - o.pos[0], r.pos[2] - o.pos[2]))
            dy = o.pos[1] - r.pos[1]
            reach, below, above = MOVABLE_RECEPTACLE_SIZE.get(r.cls, MOVABLE_RECEPTACLE_SIZE[""])
            if d < reach and -below < dy < above and d < best_d:
                best, best_d = r.idx, d
        return best

    def _static_parent(
        self, o: Obj, statics: list[Obj], spts: np.ndarray, sown: np.ndarray, sy: np.ndarray
    ) -> int | None:
        """The nearest accepting static receptacle (horizontally, to any of its points) not above o."""
        ok = np.array([o.cls in self.accepts[r.cls] for r in statics])
        dy = o.pos[1] - sy
        ok &= dy >= -0.1
        if not ok.any():
            return None
        d = np.hypot(spts[:, 0] - o.pos[0], spts[:, 2] - o.pos[2])
        dmin = np.full(len(statics), np.inf)
        np.minimum.at(dmin, sown, d)
        score = np.where(ok & (dmin <= 1.0), dmin + 0.1 * np.abs(dy), np.inf)
        k = int(np.argmin(score))
        return statics[k].idx if np.isfinite(score[k]) else None

    def _rebuild_points(self) -> None:
        pts, owner = [], []
        for o in self.objects:
            pts.append(o.points)
            owner.extend([o.idx] * len(o.points))
        self._pts = np.concatenate(pts, axis=0)
        self._owner = np.asarray(owner, dtype=np.int64)
        self._starts = np.searchsorted(self._owner, np.arange(len(self.objects)))
        self._pt_slices = [(int(self._starts[i]), len(o.points)) for i, o in enumerate(self.objects)]
        self._view = None

    def _move_object(self, o: Obj, pos: np.ndarray) -> None:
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

    # ------------------------------------------------------------------------------------------ viewing
    def camera(self, pose: AgentPose | None = None) -> np.ndarray:
        p = pose or self.pose
        return np.array([p.x, self.agent_y + self.cam_offset, p.z])

    def hidden(self, o: Obj) -> bool:
        """Removed, held (or inside what is held), or inside a closed container."""
        if o.removed:
            return True
        k: int | None = o.idx
        while k is not None:
            ob = self.objects[k]
            if k == self.held:
                return True
            if k != o.idx and ob.cls in HIDING_CLASSES and ob.openable and not ob.is_open:
                return True
            k = ob.parent
        return False

    def view(self, pose: AgentPose | None = None) -> View:
        if pose is None and self._view is not None:
            return self._view
        p = pose or self.pose
        cam = self.camera(p)
        d = self._pts - cam
        hd = np.hypot(d[:, 0], d[:, 2])
        bearing = (np.degrees(np.arctan2(d[:, 0], d[:, 2])) - p.rotation + 180.0) % 360.0 - 180.0
        elev = np.degrees(np.arctan2(-d[:, 1], np.maximum(hd, 1e-6))) - p.horizon
        eps = 1e-6
        inview = (
            (hd <= self.vis_dist + eps)
            & (np.abs(bearing) <= HALF_FOV + eps)
            & (np.abs(elev) <= HALF_FOV + eps)
        )
        # nearest in-view point per object (or the origin): owners are contiguous, so the first entry of
        # each owner's block in (owner, key) order is its argmin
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
        """Why `act` would fail now ('' if it would succeed), and the objects it acts on."""
        p = pose or self.pose
        a = act.action
        if a == "MoveAhead":
            dx, dz = HEADINGS[p.rotation]
            if (p.ix + dx, p.iz + dz) not in self.scene.navigable:
                return "blocked: the point 0.25 m ahead is not navigable", None, None
            return "", None, None
        if a in ("RotateLeft", "RotateRight"):
            return "", None, None
        if a == "LookUp":
            return (
                ("" if p.horizon - HORIZON_STEP >= HORIZON_MIN else "horizon already at its upper bound"),
                None,
                None,
            )
        if a == "LookDown":
            return (
                ("" if p.horizon + HORIZON_STEP <= HORIZON_MAX else "horizon already at its lower bound"),
                None,
                None,
            )
        if a not in INTERACTION_ACTIONS:
            return f"unknown action {a!r}", None, None
        if not act.object:
            return f"{a} needs an object", None, None
        view = self.view(pose)
        held = self.objects[self.held] if self.held is not None else None
        if a == "PutObject":
            if held is None:
                return "not holding anything", None, None
            o = self.resolve(act.object, pose, prefer_held=True)
            if o is None or o.idx != held.idx:
                return f"not holding {act.object}", None, None
            r = self.resolve(act.receptacle, pose)
            if r is None:
                return f"no visible receptacle {act.receptacle}", o, None
            if not view.visible[r.idx]:
                return f"{r.object_id} is not visible", o, r
            if not r.receptacle:
                return f"{r.cls} is not a receptacle", o, r
            if r.openable and r.cls in HIDING_CLASSES and not r.is_open:
                return f"{r.object_id} is closed", o, r
            if held.cls not in self.accepts.get(r.cls, frozenset()) and not (
                held.cls in KNIFE_CLASSES and r.cls in KNIFE_RECEPTACLES
            ):
                return f"a {r.cls} does not accept a {held.cls}", o, r
            return "", o, r
        o = self.resolve(act.object, pose)
        if o is None:
            return f"no visible object {act.object}", None, None
        if o.removed:
            return f"{o.object_id} no longer exists (sliced)", o, None
        if not view.visible[o.idx]:
            return f"{o.object_id} is not visible", o, None
        if a == "PickupObject":
            if held is not None:
                return "hand is not empty", o, None
            if o.static:
                return f"{o.cls} is not pickupable", o, None
            return "", o, None
        if a in ("OpenObject", "CloseObject"):
            if not o.openable:
                return f"{o.cls} is not openable", o, None
            if a == "OpenObject" and o.is_open:
                return f"{o.object_id} is already open", o, None
            if a == "CloseObject" and not o.is_open:
                return f"{o.object_id} is already closed", o, None
            return "", o, None
        if a in ("ToggleObjectOn", "ToggleObjectOff"):
            if not o.toggleable:
                return f"{o.cls} is not toggleable", o, None
            if a == "ToggleObjectOn" and o.is_on:
                return f"{o.object_id} is already on", o, None
            if a == "ToggleObjectOff" and not o.is_on:
                return f"{o.object_id} is already off", o, None
            return "", o, None
        if a == "SliceObject":
            if held is None or held.cls not in KNIFE_CLASSES:
                return "slicing needs a knife in hand", o, None
            if not o.sliceable:
                return f"{o.cls} is not sliceable", o, None
            if o.is_sliced:
                return f"{o.object_id} is already sliced", o, None
            return "", o, None
        return f"unknown action {a!r}", None, None

    def apply(self, act: Act) -> tuple[bool, str, Obj | None, Obj | None]:
        """Execute act: (success, reason, object, receptacle). A failed action changes nothing."""
        reason, o, r = self.check(act)
        if reason:
            return False, reason, o, r
        a, p = act.action, self.pose
        if a == "MoveAhead":
            dx, dz = HEADINGS[p.rotation]
            self.pose = AgentPose(p.ix + dx, p.iz + dz, p.rotation, p.horizon)
        elif a == "RotateLeft":
            self.pose = AgentPose(p.ix, p.iz, (p.rotation - 90) % 360, p.horizon)
        elif a == "RotateRight":
            self.pose = AgentPose(p.ix, p.iz, (p.rotation + 90) % 360, p.horizon)
        elif a == "LookUp":
            self.pose = AgentPose(p.ix, p.iz, p.rotation, p.horizon - HORIZON_STEP)
        elif a == "LookDown":
            self.pose = AgentPose(p.ix, p.iz, p.rotation, p.horizon + HORIZON_STEP)
        elif a == "PickupObject":
            assert o is not None
            self._detach(o)
            self.held = o.idx
        elif a == "PutObject":
            assert o is not None and r is not None
            self._put(o, r)
        elif a == "OpenObject":
            assert o is not None
            o.is_open = True
        elif a == "CloseObject":
            assert o is not None
            o.is_open = False
            if o.cls == "Fridge":  # ALFRED marks the fridge's contents cool when it is closed
                self._mark(o, "cold")
        elif a in ("ToggleObjectOn", "ToggleObjectOff"):
            assert o is not None
            o.is_on = a == "ToggleObjectOn"
            if o.cls == "Faucet" and o.is_on:
                basin = self._basin_of(o)
                if basin is not None:  # ALFRED cleans what is in the basin when the faucet turns on
                    self._mark(basin, "clean")
            if o.cls == "Microwave":  # ALFRED heats a microwave's contents when it is toggled
                self._mark(o, "hot")
        elif a == "SliceObject":
            assert o is not None
            self._slice(o)
        self._view = None
        return True, "", o, r

    def _detach(self, o: Obj) -> None:
        if o.parent is not None:
            self.objects[o.parent].contents.remove(o.idx)
            o.parent = None

    def _put(self, o: Obj, r: Obj) -> None:
        self.held = None
        o.parent = r.idx
        r.contents.append(o.idx)
        if r.static:
            # the object lands at the receptacle's in-view point nearest the camera, where it stays visible
            cam = self.camera()
            pts = r.points
            s, _ = self._pt_slices[r.idx]
            d = self._pts[s : s + len(pts)] - cam
            hd = np.hypot(d[:, 0], d[:, 2])
            view = self.view()
            ok = hd <= self.vis_dist + 1e-6
            bearing = (np.degrees(np.arctan2(d[:, 0], d[:, 2])) - self.pose.rotation + 180.0) % 360.0 - 180.0
            elev = np.degrees(np.arctan2(-d[:, 1], np.maximum(hd, 1e-6))) - self.pose.horizon
            ok &= (np.abs(bearing) <= HALF_FOV + 1e-6) & (np.abs(elev) <= HALF_FOV + 1e-6)
            del view
            j = int(np.argmin(np.where(ok, hd, hd + 1e3)))
            self._move_object(o, pts[j])
        else:
            self._move_object(o, r.pos)
        if r.cls == "Fridge":
            self._mark(r, "cold")
        if r.cls == "Microwave" and r.is_on:
            self._mark(r, "hot")
        if r.cls == "SinkBasin":
            faucet = self._faucet_of(r)
            if faucet is not None and faucet.is_on:
                self._mark(r, "clean")

    def _mark(self, container: Obj, flag: str) -> None:
        stack = list(container.contents)
        while stack:
            ob = self.objects[stack.pop()]
            setattr(ob, flag, True)
            if flag == "clean":
                ob.is_dirty = False
            stack.extend(ob.contents)

    def _basin_of(self, faucet: Obj) -> Obj | None:
        basins = [b for b in self.objects if b.cls == "SinkBasin"]
        if not basins:
            return None
        return min(basins, key=lambda b: float(np.hypot(*(b.pos[[0, 2]] - faucet.pos[[0, 2]]))))

    def _faucet_of(self, basin: Obj) -> Obj | None:
        faucets = [f for f in self.objects if f.cls == "Faucet"]
        if not faucets:
            return None
        f = min(faucets, key=lambda f: float(np.hypot(*(f.pos[[0, 2]] - basin.pos[[0, 2]]))))
        return f if self._basin_of(f) is basin else None

    def _slice(self, o: Obj) -> None:
        piece_cls, n = SLICE_PIECES[o.cls]
        o.is_sliced = True
        o.removed = True
        parent = o.parent
        self._detach(o)
        for k in range(n):
            pid = f"{o.object_id}|{piece_cls}_{k}"
            piece = self._add(pid, piece_cls, False, o.pos, None)
            piece.is_sliced = True
            piece.hot, piece.cold, piece.clean = o.hot, o.cold, o.clean
            if parent is not None:
                piece.parent = parent
                self.objects[parent].contents.append(piece.idx)
        self._rebuild_points()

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


def _trajectory_ids(t: Trajectory) -> list[str]:
    out: list[str] = []
    for a in t.low_actions:
        for oid in (a.object_id, a.receptacle_id):
            if oid:
                out.append(oid)
    for h in t.high_pddl:
        for k in ("objectId", "receptacleObjectId", "cleanObjectId"):
            v = h.planner_action.get(k)
            if isinstance(v, str):
                out.append(v)
    return out


# ---------------------------------------------------------------------------------------------- actions
@dataclass(frozen=True)
class Act:
    """A normalised action: name, object reference and receptacle reference (ids or class names)."""

    action: str
    object: str | None = None
    receptacle: str | None = None


def to_act(action: Any) -> Act:
    """Accept an Act, ActionSpec, LowAction, dict {"action", "object"/"object_id"/"objectId", "receptacle"...},
    an action name, or an index into ACTIONS (navigation only)."""
    if isinstance(action, Act):
        return action
    if isinstance(action, ActionSpec):
        return Act(action.action, action.object_class, action.receptacle_class)
    if isinstance(action, LowAction):
        return Act(action.action, action.object_id, action.receptacle_id)
    if isinstance(action, Mapping):
        name = action.get("action")
        if isinstance(name, (int, np.integer)):
            name = ACTIONS[int(name)]
        obj = (
            action.get("object")
            or action.get("object_id")
            or action.get("objectId")
            or action.get("object_class")
        )
        rec = (
            action.get("receptacle")
            or action.get("receptacle_id")
            or action.get("receptacleObjectId")
            or action.get("receptacle_class")
        )
        return Act(str(name), obj or None, rec or None)
    if isinstance(action, (int, np.integer)):
        return Act(ACTIONS[int(action)])
    if isinstance(action, str):
        return Act(action)
    raise UsageError(f"cannot interpret action {action!r}")


# ---------------------------------------------------------------------------------------------- the env
class AlfredEnv(gymnasium.Env):  # type: ignore[type-arg]
    """ALFRED as a gymnasium Env over the symbolic world.

    reset(seed=None, options={"trajectory": Trajectory, "expert_steps": int (optional)}) -> (obs, info)
    step(action) -> (obs, reward, terminated, truncated, info)
      action: ActionSpec | LowAction | dict | Act | action name. Interactions take an objectId or a class name.
      info: success (bool), reason (str, '' on success), action (str), object_id, receptacle_id (str|None),
            goal_satisfied (bool), step (int).
      reward: 1.0 on the step at which the goal first holds, else 0.0; terminated = the goal holds;
      truncated = max_steps reached.
    obs: {"obs_feats": float32 (K_max, F), "obs_mask": bool (K_max,), "state_feats": float32 (S,)}
    (sl3.sim.observation). The world is deterministic; `seed` only seeds gymnasium's RNG.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        data_dir: str | Path | None = None,
        scenes: SceneLibrary | None = None,
        max_steps: int = 1000,
        render_mode: str | None = None,
    ) -> None:
        from sl3.sim import observation as ob
        from sl3.alfred.paths import resolve_data_dir

        if scenes is None:
            scenes = SceneLibrary(resolve_data_dir(data_dir))
        self.scenes = scenes
        self.max_steps = max_steps
        self.render_mode = render_mode
        self.observation_space = spaces.Dict(
            {
                "obs_feats": spaces.Box(-np.inf, np.inf, (ob.MAX_OBJECTS, ob.OBJECT_FEATURES), np.float32),
                "obs_mask": spaces.MultiBinary(ob.MAX_OBJECTS),
                "state_feats": spaces.Box(-np.inf, np.inf, (ob.STATE_FEATURES,), np.float32),
            }
        )
        self.action_space = spaces.Dict(
            {
                "action": spaces.Discrete(len(ACTIONS)),
                "object": spaces.Text(max_length=120, charset=_ID_CHARS),
                "receptacle": spaces.Text(max_length=120, charset=_ID_CHARS),
            }
        )
        self.world: World | None = None
        self.steps = 0
        self._goal_done = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        traj = options.get("trajectory")
        if not isinstance(traj, Trajectory):
            raise UsageError('AlfredEnv.reset needs options={"trajectory": Trajectory}')
        scene = self.scenes.for_trajectory(traj)
        self.world = World(scene, traj, self.scenes.constants)
        self.steps = 0
        n = int(options.get("expert_steps", 0) or 0)
        for a in traj.low_actions[:n]:
            ok, reason, _, _ = self.world.apply(to_act(a))
            if not ok:
                raise UsageError(f"expert action {a} failed while restoring the prefix: {reason}")
        from sl3.sim.tasks import goal_satisfied

        self._goal_done = goal_satisfied(self.world)
        return self._obs(), {"goal_satisfied": self._goal_done, "step": 0}

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        from sl3.sim.tasks import goal_satisfied

        if self.world is None:
            raise UsageError("call reset() before step()")
        act = to_act(action)
        if act.action not in ACTIONS:
            ok, reason, o, r = False, f"unknown action {act.action!r}", None, None
        else:
            ok, reason, o, r = self.world.apply(act)
        self.steps += 1
        done = goal_satisfied(self.world)
        reward = 1.0 if done and not self._goal_done else 0.0
        self._goal_done = done
        info = {
            "success": ok,
            "reason": reason,
            "action": act.action,
            "object_id": o.object_id if o is not None else None,
            "receptacle_id": r.object_id if r is not None else None,
            "goal_satisfied": done,
            "step": self.steps,
        }
        return self._obs(), reward, done, self.steps >= self.max_steps, info

    def _obs(self) -> dict[str, np.ndarray]:
        from sl3.sim.observation import observe

        assert self.world is not None
        return observe(self.world)

    def observation_text(self) -> str:
        from sl3.sim.observation import observation_text

        assert self.world is not None
        return observation_text(self.world)

    def render(self) -> Any:
        from sl3.sim.render import render_state

        assert self.world is not None
        return render_state(self.world)


_ID_CHARS = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789|+-._")
