"""Floor-plan reconstruction for the symbolic ALFRED simulator (docs/design.md §3).

What ALFRED's data tells us about a floor plan, gathered once per floor plan and cached:

- the navigation graph: the navigable (x, z) points of `layouts/FloorPlanN-layout.npy` on the 0.25 m grid,
  united with every point where an expert trajectory of that floor plan stood (its initial pose and the
  positions its MoveAhead actions reached). The layout files miss points that AI2-THOR accepted: replaying
  train on the layout alone makes 8.9% of expert MoveAhead actions fail (17,369 of 195,054) and 13% of
  initial poses lie off the layout, while the planner's own GotoLocation targets are reached in 99.8% of
  segments with the same motion model, so the layouts, not the motion model, are incomplete.
- static objects (receptacles, appliances, lamps, faucets): one per objectId seen in low_actions, in the
  planner actions of high_pddl (objectId, receptacleObjectId, coordinateReceptacleObjectId) and in
  openable.json. An objectId `Class|x|y|z` gives the object's origin.
- visibility points of static objects: the origin, the origins of the objects that ALFRED's planner says
  rest on or in it (coordinateObjectId -> coordinateReceptacleObjectId of PickupObject/PutObject ... actions,
  over all trajectories of the floor plan), and, for objects whose origin is at floor level, points up the
  object's height (a fridge or floor lamp is seen by its body, not by its base). This stands in for
  AI2-THOR's per-object visibility points, which the data does not carry.

Pickupable objects are placed per trajectory from `scene.object_poses` (see `sl3.sim.world`).
"""

from __future__ import annotations

import gzip
import hashlib
import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sl3.alfred.constants import CLASS_HEIGHT, FLOOR_LEVEL, GRID, MOTIONS
from sl3.alfred.data import Layout, load_constants, load_layout
from sl3.alfred.language import object_class
from sl3.alfred.records import Trajectory
from sl3.io import atomic_write, cache_dir
from sl3.sim.geometry import AgentPose, step_pose

__all__ = [
    "CACHE_VERSION",
    "GRID",
    "FloorPlanScene",
    "SceneLibrary",
    "StaticObject",
    "build_scenes",
    "format_object_id",
    "grid_index",
    "parse_object_id",
    "scenes_from_trajectories",
]

CACHE_VERSION = 5  # 5: scenes record their splits (seen vs unseen floor plans)


def grid_index(v: float) -> int:
    return round(v / GRID)


def parse_object_id(object_id: str) -> tuple[str, tuple[float, float, float]]:
    """'Fridge|-02.10|+00.00|+01.07' -> ('Fridge', (-2.10, 0.0, 1.07)); sliced/basin suffixes keep the
    parent's coordinates and take the suffix's class."""
    parts = object_id.split("|")
    return object_class(object_id), (float(parts[1]), float(parts[2]), float(parts[3]))


def format_object_id(cls: str, x: float, y: float, z: float) -> str:
    """An objectId in ALFRED's format (sign, two digits, two decimals)."""
    return f"{cls}|{x:+06.2f}|{y:+06.2f}|{z:+06.2f}"


@dataclass(frozen=True)
class StaticObject:
    object_id: str
    cls: str
    position: tuple[float, float, float]
    points: np.ndarray  # (M, 3) visibility points (x, y, z), first row = origin
    interact_pose: tuple[float, float, float, float] | None = None  # from openable.json


@dataclass
class FloorPlanScene:
    """A reconstructed floor plan: navigation graph and static objects.

    navigable: set of (ix, iz) grid indices (x = ix * 0.25 m).
    """

    floor_plan: str
    navigable: set[tuple[int, int]]
    layout_points: int
    statics: dict[str, StaticObject]
    pickupable_classes: set[str] = field(default_factory=set)
    task_ids: set[str] = field(default_factory=set)  # trajectories whose evidence is included
    splits: set[str] = field(default_factory=set)  # the splits of those trajectories
    unseen: bool = False  # built the unseen way (sl3.sim.unseen), for one episode; never cached

    def merged_with(self, other: FloorPlanScene) -> FloorPlanScene:
        statics = dict(self.statics)
        for k, v in other.statics.items():
            if k not in statics:
                statics[k] = v
        return FloorPlanScene(
            self.floor_plan,
            self.navigable | other.navigable,
            self.layout_points,
            statics,
            self.pickupable_classes | other.pickupable_classes,
            self.task_ids | other.task_ids,
            self.splits | other.splits,
        )


# ----------------------------------------------------------------------------------------------- building
class _Collector:
    """Accumulates evidence about one floor plan from trajectories (as compact JSON dicts)."""

    def __init__(self) -> None:
        self.nav: set[tuple[int, int]] = set()
        self.ids: set[str] = set()
        self.links: dict[str, list[tuple[float, float, float]]] = {}  # receptacle (cls, pos) key -> points
        self.coord_receptacles: list[
            tuple[str, tuple[float, float, float], tuple[float, float, float] | None]
        ] = []
        self.pickupable_classes: set[str] = set()
        self.task_ids: set[str] = set()
        self.splits: set[str] = set()  # the splits the trajectories come from

    def add(self, d: Mapping[str, Any]) -> None:
        """Everything one trajectory shows: its initial state and its expert's route."""
        self.add_initial_state(d)
        self.add_route(d)

    def add_initial_state(self, d: Mapping[str, Any]) -> None:
        """What the real environment shows any agent at the start of the episode: the start cell and the
        classes of the pickupables placed (scene.object_poses). Nothing of the expert's route."""
        self.task_ids.add(str(d["task_id"]))
        if d.get("split"):
            self.splits.add(str(d["split"]))
        sc = d["scene"]
        for p in sc.get("object_poses", []):
            self.pickupable_classes.add(p["objectName"].split("_")[0])
        ia = sc["init_action"]
        self.nav.add((grid_index(float(ia["x"])), grid_index(float(ia["z"]))))

    def add_route(self, d: Mapping[str, Any]) -> None:
        """What only the expert's actions reveal: the cells its MoveAhead actions reached, the objectIds it
        and ALFRED's planner named, and where the planner says objects rest."""
        ia = d["scene"]["init_action"]
        # the horizon does not matter for where the expert stands
        pose = AgentPose(grid_index(float(ia["x"])), grid_index(float(ia["z"])), round(float(ia["rotation"])) % 360, 0)
        for a in d["low_actions"]:
            act = a["action"]
            if act in MOTIONS:  # every expert action succeeded in AI2-THOR, so the motion model replays it
                pose = step_pose(pose, act)
                if MOTIONS[act].ahead:
                    self.nav.add((pose.ix, pose.iz))
            for k in ("objectId", "receptacleObjectId"):
                if a.get(k):
                    self.ids.add(a[k])
        for h in d["high_pddl"]:
            pa = h.get("planner_action", {})
            for k in ("objectId", "receptacleObjectId"):
                if isinstance(pa.get(k), str):
                    self.ids.add(pa[k])
            cr = pa.get("coordinateReceptacleObjectId")
            co = pa.get("coordinateObjectId")
            if cr and h["action"] in ("PickupObject", "PutObject"):
                rpos = _coord(cr[1])
                opos = _coord(co[1]) if co and h["action"] == "PickupObject" else None
                self.coord_receptacles.append((str(cr[0]), rpos, opos))

    def update(self, other: _Collector) -> None:
        """Add another collector's evidence (the union of what two sets of trajectories show)."""
        self.nav |= other.nav
        self.ids |= other.ids
        self.coord_receptacles.extend(other.coord_receptacles)
        self.pickupable_classes |= other.pickupable_classes
        self.task_ids |= other.task_ids
        self.splits |= other.splits


def _coord(v: Any) -> tuple[float, float, float]:
    # planner coordinates: [4x, 4x, 4z, 4z, 4y, 4y] (grid units) -> (x, y, z) metres
    return (float(v[0]) / 4.0, float(v[4]) / 4.0, float(v[2]) / 4.0)


def _finish(data_dir: Path, floor_plan: str, col: _Collector, layout: Layout | None = None) -> FloorPlanScene:
    layout = layout if layout is not None else load_layout(data_dir, floor_plan)
    nav = {(grid_index(x), grid_index(z)) for x, z in layout.navigable}
    n_layout = len(nav)
    nav |= col.nav
    pick = col.pickupable_classes
    raw: dict[str, tuple[str, tuple[float, float, float]]] = {}
    for oid in col.ids | set(layout.openable):
        cls, pos = parse_object_id(oid)
        if cls in pick or len(oid.split("|")) > 4 and cls.endswith(("Sliced", "Cracked")):
            continue
        raw[oid] = (cls, pos)
    # receptacles known only from the planner's coordinates become static objects too
    extra: dict[str, list[tuple[float, float, float]]] = {}
    for cls, rpos, opos in col.coord_receptacles:
        if cls in pick:
            continue
        oid = _nearest_static(raw, cls, rpos, 0.3)
        if oid is None:
            oid = format_object_id(cls, *rpos)
            raw[oid] = (cls, rpos)
        if opos is not None:
            extra.setdefault(oid, []).append(opos)
    statics: dict[str, StaticObject] = {}
    for oid, (cls, pos) in sorted(raw.items()):
        pts = [pos]
        if pos[1] < FLOOR_LEVEL and cls in CLASS_HEIGHT:
            h = CLASS_HEIGHT[cls]
            pts += [(pos[0], pos[1] + f * h, pos[2]) for f in (0.33, 0.66, 1.0)]
        for p in extra.get(oid, []):
            if all(abs(p[0] - q[0]) + abs(p[1] - q[1]) + abs(p[2] - q[2]) > 0.05 for q in pts):
                pts.append(p)
        statics[oid] = StaticObject(
            oid, cls, pos, np.asarray(pts, dtype=np.float64), layout.openable.get(oid)
        )
    return FloorPlanScene(floor_plan, nav, n_layout, statics, set(pick), set(col.task_ids), set(col.splits))


def _nearest_static(
    raw: Mapping[str, tuple[str, tuple[float, float, float]]],
    cls: str,
    pos: tuple[float, float, float],
    tol: float,
) -> str | None:
    best, best_d = None, tol
    for oid, (c, p) in raw.items():
        if c != cls:
            continue
        d = float(np.hypot(p[0] - pos[0], p[2] - pos[2]) + abs(p[1] - pos[1]) * 0.5)
        if d <= best_d:
            best, best_d = oid, d
    return best


def build_scenes(data_dir: Path | str, records: Iterable[Mapping[str, Any]]) -> dict[str, FloorPlanScene]:
    """Reconstruct every floor plan that the given compact trajectory dicts visit."""
    cols: dict[str, _Collector] = {}
    for d in records:
        cols.setdefault(str(d["scene"]["floor_plan"]), _Collector()).add(d)
    return {fp: _finish(Path(data_dir), fp, c) for fp, c in sorted(cols.items())}


def scenes_from_trajectories(
    data_dir: Path | str, trajectories: Iterable[Trajectory]
) -> dict[str, FloorPlanScene]:
    """Same as build_scenes, from loaded Trajectory records (used for one trajectory at a time)."""
    from sl3.alfred.records import trajectory_to_dict

    return build_scenes(data_dir, (trajectory_to_dict(t) for t in trajectories))


# ----------------------------------------------------------------------------------------------- caching
def _data_key(data_dir: Path) -> str:
    h = hashlib.sha1(f"v{CACHE_VERSION}".encode())
    for p in sorted(data_dir.glob("*.jsonl.gz")) + [data_dir / "constants.json"]:
        if p.name.startswith("valid_unseen"):
            continue
        st = p.stat()
        h.update(f"{p.resolve()}:{st.st_size}:{int(st.st_mtime)}".encode())
    layouts = data_dir / "layouts"
    if layouts.is_dir():
        h.update(str(sorted((q.name, q.stat().st_size) for q in layouts.iterdir())).encode())
    return h.hexdigest()[:16]


def _to_json(s: FloorPlanScene) -> dict[str, Any]:
    return {
        "floor_plan": s.floor_plan,
        "navigable": sorted(s.navigable),
        "layout_points": s.layout_points,
        "pickupable_classes": sorted(s.pickupable_classes),
        "task_ids": sorted(s.task_ids),
        "splits": sorted(s.splits),
        "statics": [
            [o.object_id, o.cls, list(o.position), o.points.round(4).tolist(), o.interact_pose]
            for o in s.statics.values()
        ],
    }


def _from_json(d: Mapping[str, Any]) -> FloorPlanScene:
    statics = {}
    for oid, cls, pos, pts, ip in d["statics"]:
        statics[oid] = StaticObject(
            oid,
            cls,
            tuple(pos),
            np.asarray(pts, dtype=np.float64),
            tuple(ip) if ip else None,  # type: ignore[arg-type]
        )
    return FloorPlanScene(
        d["floor_plan"],
        {(int(a), int(b)) for a, b in d["navigable"]},
        int(d["layout_points"]),
        statics,
        set(d["pickupable_classes"]),
        set(d.get("task_ids", [])),
        set(d.get("splits", [])),
    )


class SceneLibrary:
    """All floor plans of a data directory, reconstructed from every split present (never valid_unseen).

    Built once (about 10 s for ALFRED train + valid_seen) and cached as JSON under $SL3_CACHE
    (default ~/.cache/sl3), keyed by the data files' names, sizes and times. A floor plan that no training
    split covers is unseen: its scenes are built per episode the unseen way (sl3.sim.unseen), from the
    split files other than train, which training therefore never reads. A library given its scenes
    (`scenes=`, `from_trajectories`) uses them as they are.
    """

    def __init__(self, data_dir: Path | str, scenes: dict[str, FloorPlanScene] | None = None) -> None:
        self.data_dir = Path(data_dir)
        self._scenes = scenes
        self._explicit = scenes is not None
        self._merged: dict[tuple[str, str], FloorPlanScene] = {}
        self._episodes: dict[str, dict[str, Any]] | None = None  # unseen floor plan -> task_id -> evidence
        self.constants = load_constants(self.data_dir)

    @classmethod
    def from_trajectories(cls, data_dir: Path | str, trajectories: Iterable[Trajectory]) -> SceneLibrary:
        return cls(data_dir, scenes_from_trajectories(data_dir, trajectories))

    def _load(self) -> dict[str, FloorPlanScene]:
        if self._scenes is not None:
            return self._scenes
        path = cache_dir() / f"scenes-{_data_key(self.data_dir)}.json.gz"
        if path.exists():
            try:
                with gzip.open(path, "rt", encoding="utf-8") as f:
                    self._scenes = {d["floor_plan"]: _from_json(d) for d in json.load(f)}
                return self._scenes
            except (OSError, ValueError, KeyError, EOFError):
                pass  # a broken cache is rebuilt
        from sl3.alfred.data import read_records

        def records() -> Iterable[Mapping[str, Any]]:
            for split_path in sorted(self.data_dir.glob("*.jsonl.gz")):
                if split_path.name.startswith("valid_unseen"):
                    continue  # held out by project rule
                for _, obj, _err in read_records(split_path):
                    if obj is not None:
                        obj["split"] = split_path.name[: -len(".jsonl.gz")]  # the file says, not the record
                        yield obj

        self._scenes = build_scenes(self.data_dir, records())
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            scenes = [_to_json(sc) for sc in self._scenes.values()]

            def write(tmp: Path) -> None:
                with gzip.open(tmp, "wt", encoding="utf-8") as f:
                    json.dump(scenes, f)

            atomic_write(path, write)
        except OSError:
            pass  # caching is an optimisation only
        return self._scenes

    @property
    def floor_plans(self) -> list[str]:
        return sorted(self._load())

    def get(self, floor_plan: str) -> FloorPlanScene | None:
        return self._load().get(floor_plan)

    def is_unseen(self, floor_plan: str) -> bool:
        """No training split covers this floor plan (a library given its scenes has none unseen)."""
        if self._explicit:
            return False
        from sl3.alfred.splits import TRAINING_SPLITS

        base = self.get(floor_plan)
        return base is None or not base.splits & set(TRAINING_SPLITS)

    def prepare(self, trajectories: Iterable[Trajectory]) -> None:
        """Load what these trajectories' scenes need (before forking workers)."""
        fps = {t.scene.floor_plan for t in trajectories}
        if any(self.is_unseen(fp) for fp in fps):
            self._unseen_episodes()

    def _unseen_episodes(self) -> dict[str, dict[str, Any]]:
        if self._episodes is None:
            from sl3.sim.unseen import read_episodes

            eps = read_episodes(self.data_dir)
            self._episodes = {fp: e for fp, e in eps.items() if self.is_unseen(fp)}
        return self._episodes

    def for_trajectory(self, traj: Trajectory) -> FloorPlanScene:
        """The floor plan of `traj`. Seen: always including the objects and positions of `traj` itself.
        Unseen: built the unseen way, without traj's own route (sl3.sim.unseen)."""
        fp = traj.scene.floor_plan
        unseen = self.is_unseen(fp)
        base = self.get(fp)
        if not unseen and base is not None and traj.task_id in base.task_ids:
            return base
        key = (fp, traj.task_id)
        if key in self._merged:
            return self._merged[key]
        if unseen:
            from sl3.sim.unseen import unseen_scene

            merged = unseen_scene(self.data_dir, self._unseen_episodes().get(fp, {}), traj)
        else:
            own = scenes_from_trajectories(self.data_dir, [traj])[fp]
            merged = own if base is None else base.merged_with(own)
        if len(self._merged) > 64:
            self._merged.clear()
        self._merged[key] = merged
        return merged

    def sources(self, traj: Trajectory) -> dict[str, Any]:
        """What traj's scene is built from (see sl3.sim.unseen.scene_sources)."""
        fp = traj.scene.floor_plan
        if self.is_unseen(fp):
            others = set(self._unseen_episodes().get(fp, {})) - {traj.task_id}
            from sl3.sim.unseen import has_layout

            return {"unseen": True, "layout": has_layout(self.data_dir, fp), "other_episodes": len(others),
                    "own_initial_state": True, "own_expert_route": False}
        base = self.get(fp)
        others = (base.task_ids if base is not None else set()) - {traj.task_id}
        return {"unseen": False, "layout": True, "other_episodes": len(others), "own_initial_state": True,
                "own_expert_route": True}


def scene_sources(data_dir: Path | str | SceneLibrary, trajectories: Iterable[Trajectory]) -> dict[str, Any]:
    """What the scenes of these episodes were built from, per floor plan (for `--json` outputs)."""
    from sl3.sim.unseen import scene_sources as sources

    lib = data_dir if isinstance(data_dir, SceneLibrary) else SceneLibrary(data_dir)
    return sources(lib, list(trajectories))
