"""Typed, immutable records of one ALFRED trajectory (the compact form of ../shared/data/alfred/README.md).

Both loaders (compact `SPLIT.jsonl.gz` and the official `json_2.1.0` tree) produce these records.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


class FrozenDict(dict):  # type: ignore[type-arg]
    """A read-only dict for the free-form parts of a record (planner actions); picklable."""

    def _readonly(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("record fields are immutable")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = _readonly  # type: ignore[assignment]

    def __reduce__(self) -> tuple[Any, ...]:
        return (FrozenDict, (dict(self),))

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(tuple(sorted((k, repr(v)) for k, v in self.items())))


def freeze(value: Any) -> Any:
    """Deep-freeze JSON values: dicts -> FrozenDict, lists -> tuples."""
    if isinstance(value, dict):
        return FrozenDict({k: freeze(v) for k, v in value.items()})
    if isinstance(value, list):
        return tuple(freeze(v) for v in value)
    return value


def thaw(value: Any) -> Any:
    """Inverse of freeze, for writing JSON."""
    if isinstance(value, Mapping):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [thaw(v) for v in value]
    return value


@dataclass(frozen=True)
class Pose:
    """Agent pose: position in metres, rotation in degrees {0, 90, 180, 270}, camera horizon in degrees."""

    x: float
    y: float
    z: float
    rotation: float
    horizon: float


@dataclass(frozen=True)
class ObjectPose:
    """Initial pose of a pickupable object; `name` is ALFRED's objectName (class + '_' + hash)."""

    name: str
    cls: str
    x: float
    y: float
    z: float
    rotation: tuple[float, float, float]


@dataclass(frozen=True)
class ObjectToggle:
    object_type: str
    is_on: bool


@dataclass(frozen=True)
class Scene:
    floor_plan: str
    scene_num: int
    random_seed: int
    init_pose: Pose
    object_poses: tuple[ObjectPose, ...]
    object_toggles: tuple[ObjectToggle, ...]
    dirty_and_empty: bool


@dataclass(frozen=True)
class PddlParams:
    object_target: str
    parent_target: str
    mrecep_target: str
    toggle_target: str
    object_sliced: bool


@dataclass(frozen=True)
class Annotation:
    """One crowd worker's language: the goal (task_desc) and one step description per subgoal."""

    task_desc: str
    high_descs: tuple[str, ...]
    votes: tuple[int, ...]


@dataclass(frozen=True)
class Subgoal:
    """A high_pddl entry: the planner's subgoal (GotoLocation, PickupObject, ..., NoOp)."""

    high_idx: int
    action: str
    args: tuple[str, ...]
    planner_action: FrozenDict


@dataclass(frozen=True)
class LowAction:
    """One of ALFRED's 12 low-level actions; interactions carry the objectId (and receptacle) they act on."""

    high_idx: int
    action: str
    object_id: str | None = None
    receptacle_id: str | None = None


@dataclass(frozen=True)
class Trajectory:
    path: str
    split: str
    task_id: str
    task_type: str
    pddl_params: PddlParams
    scene: Scene
    anns: tuple[Annotation, ...]
    high_pddl: tuple[Subgoal, ...]
    low_actions: tuple[LowAction, ...]

    @property
    def subgoals(self) -> tuple[Subgoal, ...]:
        """The K non-NoOp subgoals; low_actions[i].high_idx indexes into these."""
        return tuple(s for s in self.high_pddl if s.action != "NoOp")

    @property
    def num_subgoals(self) -> int:
        return len(self.subgoals)

    @property
    def gold_segments(self) -> tuple[int, ...]:
        return tuple(a.high_idx for a in self.low_actions)


def _f(d: Mapping[str, Any], key: str) -> float:
    return float(d[key])


def trajectory_from_dict(d: Mapping[str, Any]) -> Trajectory:
    """Build a Trajectory from one compact JSON object. Raises KeyError/TypeError/ValueError on bad shape
    (the loader turns those into a DataError naming the file and line)."""
    sc = d["scene"]
    ia = sc["init_action"]
    init_pose = Pose(_f(ia, "x"), _f(ia, "y"), _f(ia, "z"), _f(ia, "rotation"), _f(ia, "horizon"))
    poses = tuple(
        ObjectPose(
            name=p["objectName"],
            cls=p["objectName"].split("_")[0],
            x=_f(p["position"], "x"),
            y=_f(p["position"], "y"),
            z=_f(p["position"], "z"),
            rotation=(_f(p["rotation"], "x"), _f(p["rotation"], "y"), _f(p["rotation"], "z")),
        )
        for p in sc.get("object_poses", [])
    )
    toggles = tuple(ObjectToggle(t["objectType"], bool(t["isOn"])) for t in sc.get("object_toggles", []))
    scene = Scene(
        floor_plan=str(sc["floor_plan"]),
        scene_num=int(sc["scene_num"]),
        random_seed=int(sc.get("random_seed", 0)),
        init_pose=init_pose,
        object_poses=poses,
        object_toggles=toggles,
        dirty_and_empty=bool(sc.get("dirty_and_empty", False)),
    )
    pp = d["pddl_params"]
    pddl = PddlParams(
        object_target=pp.get("object_target", "") or "",
        parent_target=pp.get("parent_target", "") or "",
        mrecep_target=pp.get("mrecep_target", "") or "",
        toggle_target=pp.get("toggle_target", "") or "",
        object_sliced=bool(pp.get("object_sliced", False)),
    )
    anns = tuple(
        Annotation(
            task_desc=str(a["task_desc"]),
            high_descs=tuple(str(h) for h in a["high_descs"]),
            votes=tuple(int(v) for v in a.get("votes", [])),
        )
        for a in d["anns"]
    )
    high = tuple(
        Subgoal(
            high_idx=int(h["high_idx"]),
            action=str(h["action"]),
            args=tuple(str(x) for x in h.get("args", [])),
            planner_action=freeze(h.get("planner_action", {})),
        )
        for h in d["high_pddl"]
    )
    low = tuple(
        LowAction(
            high_idx=int(a["high_idx"]),
            action=str(a["action"]),
            object_id=a.get("objectId"),
            receptacle_id=a.get("receptacleObjectId"),
        )
        for a in d["low_actions"]
    )
    return Trajectory(
        path=str(d.get("path", "")),
        split=str(d.get("split", "")),
        task_id=str(d["task_id"]),
        task_type=str(d["task_type"]),
        pddl_params=pddl,
        scene=scene,
        anns=anns,
        high_pddl=high,
        low_actions=low,
    )


def trajectory_to_dict(t: Trajectory) -> dict[str, Any]:
    """The compact JSON object of a Trajectory (inverse of trajectory_from_dict)."""
    s = t.scene
    return {
        "path": t.path,
        "split": t.split,
        "task_id": t.task_id,
        "task_type": t.task_type,
        "pddl_params": {
            "mrecep_target": t.pddl_params.mrecep_target,
            "object_sliced": t.pddl_params.object_sliced,
            "object_target": t.pddl_params.object_target,
            "parent_target": t.pddl_params.parent_target,
            "toggle_target": t.pddl_params.toggle_target,
        },
        "scene": {
            "floor_plan": s.floor_plan,
            "scene_num": s.scene_num,
            "init_action": {
                "action": "TeleportFull",
                "horizon": s.init_pose.horizon,
                "rotateOnTeleport": True,
                "rotation": s.init_pose.rotation,
                "x": s.init_pose.x,
                "y": s.init_pose.y,
                "z": s.init_pose.z,
            },
            "object_poses": [
                {
                    "objectName": p.name,
                    "position": {"x": p.x, "y": p.y, "z": p.z},
                    "rotation": dict(zip("xyz", p.rotation)),
                }
                for p in s.object_poses
            ],
            "object_toggles": [{"isOn": o.is_on, "objectType": o.object_type} for o in s.object_toggles],
            "dirty_and_empty": s.dirty_and_empty,
            "random_seed": s.random_seed,
        },
        "anns": [
            {"task_desc": a.task_desc, "high_descs": list(a.high_descs), "votes": list(a.votes)} for a in t.anns
        ],
        "high_pddl": [
            {"high_idx": h.high_idx, "action": h.action, "args": list(h.args), "planner_action": thaw(h.planner_action)}
            for h in t.high_pddl
        ],
        "low_actions": [
            {
                "high_idx": a.high_idx,
                "action": a.action,
                **({"objectId": a.object_id} if a.object_id is not None else {}),
                **({"receptacleObjectId": a.receptacle_id} if a.receptacle_id is not None else {}),
            }
            for a in t.low_actions
        ],
    }
