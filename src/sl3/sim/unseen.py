"""Scenes of unseen floor plans, built "the unseen way" (docs/design.md §2, docs/simulator.md).

A floor plan that no training split (`sl3.alfred.splits.TRAINING_SPLITS`: train) covers is unseen. Its
scene may use what the real environment would show any agent and never the evaluated episode's own expert
route:

- the layout files (navigable points, openable objects with their interaction poses);
- every other episode of the same floor plan in any split (leave one episode out): their initial states and
  their experts' routes, objectIds and planner coordinates;
- the episode's own initial state: its start cell and the objects placed (`scene.object_poses`, placed per
  episode by `sl3.sim.populate`, with their toggles, dirt and the receptacle each starts in, which AI2-THOR
  reports at the start as an object's parentReceptacles; sl3 reads it from the planner's naming of it and
  only picks among the objects already in the scene).

Nothing that only the episode's own low_actions or planner actions reveal (a cell its expert walked, an
objectId only it names, a place where only its planner says an object rests) enters the scene. Seen floor
plans keep their scene as before (every trajectory of the data directory, the episode's own included).

Two rules stand in for the evidence the own route would have given (measured on train floor plans treated
as unseen, never on the reporting set: docs/simulator.md, "Unseen floor plans"):

- a start cell off the known graph is a hole in the layout (the layout files were made with one placement
  of the objects; a hole is object-sized), so its four neighbours are navigable too;
- a static receptacle is seen where the objects of the episode's initial state rest on or in it (their
  positions become its visibility points, after initial containment: `sl3.sim.populate`), as the seen way
  uses the places ALFRED's planner picks objects from.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sl3.alfred.constants import HEADINGS
from sl3.alfred.records import Trajectory, trajectory_to_dict
from sl3.alfred.splits import TRAINING_SPLITS

from sl3.sim.floorplan import Evidence, FloorPlanScene, build_scene, grid_index

if TYPE_CHECKING:
    from sl3.alfred.data import Layout
    from sl3.sim.scene import SceneLibrary

log = logging.getLogger(__name__)

__all__ = ["RULES_VERSION", "has_layout", "read_episodes", "scene_sources", "unseen_scene"]

# Bumped whenever what an unseen scene holds changes (observation caches of unseen splits are keyed by it).
RULES_VERSION = 1


def read_episodes(data_dir: Path, floor_plans: set[str] | None = None,
                  splits: Iterable[str] | None = None) -> dict[str, dict[str, Evidence]]:
    """floor plan -> task_id -> what that one episode shows (initial state and expert route), from every
    split file but the training ones (an unseen floor plan occurs in none of them by definition).
    floor_plans: keep only these (None: all); splits: read these split files instead (benchmarks)."""
    from sl3.alfred.data import read_records

    out: dict[str, dict[str, Evidence]] = {}
    for path in sorted(Path(data_dir).glob("*.jsonl.gz")):
        split = path.name[: -len(".jsonl.gz")]
        if (split in TRAINING_SPLITS) if splits is None else (split not in set(splits)):
            continue
        for _, obj, _err in read_records(path):
            if obj is None:
                continue
            fp = str(obj["scene"]["floor_plan"])
            if floor_plans is not None and fp not in floor_plans:
                continue
            obj["split"] = split
            col = Evidence()
            col.add(obj)
            out.setdefault(fp, {})[str(obj["task_id"])] = col
    return out


def unseen_scene(data_dir: Path, episodes: Mapping[str, Evidence], traj: Trajectory) -> FloorPlanScene:
    """The scene of traj's (unseen) floor plan: the layout, every other episode of `episodes`, and traj's
    own initial state; never traj's own route."""
    col = Evidence()
    for task_id, c in episodes.items():
        if task_id != traj.task_id:
            col.update(c)
    p = traj.scene.init_pose
    start = (grid_index(p.x), grid_index(p.z))
    layout = _layout(Path(data_dir), traj.scene.floor_plan)
    known = start in col.nav or start in {(grid_index(x), grid_index(z)) for x, z in layout.navigable}
    col.add_initial_state(trajectory_to_dict(traj))
    scene = build_scene(Path(data_dir), traj.scene.floor_plan, col, layout)
    scene.unseen = True
    _open_start_hole(scene, start, known)
    return scene


def _open_start_hole(scene: FloorPlanScene, start: tuple[int, int], known: bool) -> None:
    """A start cell that neither the layout nor another episode knows: its four neighbours are navigable."""
    if not known:
        scene.navigable |= {(start[0] + dx, start[1] + dz) for dx, dz in HEADINGS.values()}


def has_layout(data_dir: Path, floor_plan: str) -> bool:
    return (Path(data_dir) / "layouts" / f"{floor_plan}-layout.npy").exists()


def _layout(data_dir: Path, floor_plan: str) -> Layout:
    """The floor plan's layout files; a data directory without them (an unseen floor plan's layouts not
    shipped) gives an empty layout, so the scene rests on the other episodes alone (scene_sources says so)."""
    from sl3.alfred.data import Layout, load_layout

    if has_layout(data_dir, floor_plan):
        return load_layout(data_dir, floor_plan)
    if floor_plan not in _WARNED:
        _WARNED.add(floor_plan)
        log.warning("no layout files for unseen %s in %s/layouts: its scenes use the other episodes only",
                    floor_plan, data_dir)
    return Layout(floor_plan, np.zeros((0, 2)), (), {})


_WARNED: set[str] = set()


def scene_sources(lib: SceneLibrary, trajectories: Iterable[Trajectory]) -> dict[str, Any]:
    """What the scenes of these episodes were built from, for `--json` outputs: per floor plan whether it
    is unseen, and whether its scenes used the layout, other episodes (how many), the episode's own
    initial state and the episode's own expert route; the top level sums it up over all episodes
    ("other_episodes": the fewest any scene used)."""
    by_fp: dict[str, dict[str, Any]] = {}
    for t in trajectories:
        src = lib.sources(t)
        row = by_fp.setdefault(t.scene.floor_plan, {**src, "trajectories": 0})
        row["trajectories"] += 1
        row["other_episodes"] = min(row["other_episodes"], src["other_episodes"])
        row["own_expert_route"] = row["own_expert_route"] or src["own_expert_route"]
    rows = list(by_fp.values())
    return {
        "layout": all(r["layout"] for r in rows),
        "other_episodes": min((r["other_episodes"] for r in rows), default=0),
        "own_initial_state": all(r["own_initial_state"] for r in rows),
        "own_expert_route": any(r["own_expert_route"] for r in rows),
        "unseen_floor_plans": sorted(fp for fp, r in by_fp.items() if r["unseen"]),
        "unseen_trajectories": sum(r["trajectories"] for r in rows if r["unseen"]),
        "trajectories": sum(r["trajectories"] for r in rows),
        "by_floor_plan": dict(sorted(by_fp.items())),
    }
