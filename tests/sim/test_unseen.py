"""Scenes of unseen floor plans hold nothing that only the evaluated episode's own expert revealed; every
command accepts valid_unseen (and any split present) and refuses an unknown one with one line."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sl3.alfred.constants import MOTIONS
from sl3.alfred.data import load_layout, load_split
from sl3.alfred.language import object_class
from sl3.cli import main
from sl3.sim.geometry import AgentPose, step_pose
from sl3.sim.scene import SceneLibrary, grid_index, parse_object_id
from tests.sim.unseen_data import FLOOR_PLAN, make_unseen_dir, records


@pytest.fixture(scope="module")
def unseen_dir(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Any:
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SL3_CACHE", str(tmp_path_factory.mktemp("cache")))
        yield make_unseen_dir(data_dir, tmp_path_factory.mktemp("unseen"))


def _cells(d: dict[str, Any]) -> tuple[set[tuple[int, int]], set[tuple[int, int]]]:
    """(start cell, the cells its expert's route reveals: MoveAhead positions and planner locations)."""
    ia = d["scene"]["init_action"]
    pose = AgentPose(grid_index(ia["x"]), grid_index(ia["z"]), round(ia["rotation"]) % 360, 0)
    start, route = {(pose.ix, pose.iz)}, set()
    for a in d["low_actions"]:
        if a["action"] in MOTIONS:
            pose = step_pose(pose, a["action"])
            route.add((pose.ix, pose.iz))
    for h in d["high_pddl"]:
        loc = h.get("planner_action", {}).get("location")
        if isinstance(loc, str) and loc.startswith("loc|"):
            route.add((int(loc.split("|")[1]), int(loc.split("|")[2])))
    return start, route


def _positions(d: dict[str, Any], pickupable: set[str]) -> tuple[set[str], list[tuple[float, float, float]]]:
    """The static objectIds its route names, and the static positions its planner actions give."""
    ids, pos = set(), []
    for a in d["low_actions"]:
        ids |= {a[k] for k in ("objectId", "receptacleObjectId") if a.get(k)}
    for h in d["high_pddl"]:
        pa = h.get("planner_action", {})
        ids |= {pa[k] for k in ("objectId", "receptacleObjectId") if isinstance(pa.get(k), str)}
        for k in ("coordinateReceptacleObjectId", "coordinateObjectId"):
            if pa.get(k):
                v = pa[k][1]
                pos.append((v[0] / 4, v[4] / 4, v[2] / 4))
    ids = {i for i in ids if object_class(i) not in pickupable and len(i.split("|")) == 4}
    return ids, pos + [parse_object_id(i)[1] for i in ids]


def test_unseen_scene_holds_nothing_only_the_own_expert_revealed(unseen_dir: Path) -> None:
    recs = records(unseen_dir / "valid_unseen.jsonl.gz")
    layout = load_layout(unseen_dir, FLOOR_PLAN)
    lay = {(grid_index(x), grid_index(z)) for x, z in layout.navigable}
    trajs = {t.task_id: t for t in load_split(unseen_dir, "valid_unseen").trajectories}
    lib = SceneLibrary(unseen_dir)
    assert lib.is_unseen(FLOOR_PLAN)
    pick = {p["objectName"].split("_")[0] for d in recs for p in d["scene"]["object_poses"]}
    leaks_caught = positions_checked = 0
    for d in recs:
        others = [o for o in recs if o["task_id"] != d["task_id"]]
        start, route = _cells(d)
        allowed = lay | start | set().union(*(set().union(*_cells(o)) for o in others))
        if not start <= allowed - start:  # a start off the known graph opens its 4 neighbours (initial state)
            (sx, sz), = start
            allowed |= {(sx + 1, sz), (sx - 1, sz), (sx, sz + 1), (sx, sz - 1)}
        own_only = route - allowed
        own_ids, own_pos = _positions(d, pick)
        other_ids, other_pos = set(layout.openable), []
        for o in others:
            i, p = _positions(o, pick)
            other_ids |= i
            other_pos += p
        initial = [(p["position"]["x"], p["position"]["y"], p["position"]["z"]) for p in d["scene"]["object_poses"]]
        known = np.asarray(other_pos + [parse_object_id(i)[1] for i in other_ids] + initial)
        pos_only = [p for p in own_pos if np.min(np.abs(known - p).sum(axis=1)) > 0.02]

        scene = lib.for_trajectory(trajs[d["task_id"]])
        assert scene.navigable <= allowed and not scene.navigable & own_only
        assert not (own_ids - other_ids) & set(scene.statics)
        pts = np.concatenate([s.points for s in scene.statics.values()])
        positions_checked += len(pos_only)
        for p in pos_only:
            assert np.min(np.abs(pts - p).sum(axis=1)) > 0.02, p
        for s in scene.statics.values():  # the only poses in a scene: openable.json's interaction poses
            assert s.interact_pose is None or s.interact_pose == layout.openable[s.object_id]
        # the seen way (the episode's own records merged in) would have leaked them: the test can tell
        seen = SceneLibrary.from_trajectories(unseen_dir, [trajs[d["task_id"]]]).for_trajectory(trajs[d["task_id"]])
        leaks_caught += bool(own_only & seen.navigable or (own_ids - other_ids) & set(seen.statics))
    assert leaks_caught >= 1 and positions_checked >= 1  # not vacuous on this floor plan


def test_sim_replay_valid_unseen_says_its_scene_sources(unseen_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "replay", "--split", "valid_unseen", "--data", str(unseen_dir), "--limit", "12",
                 "--workers", "1", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["split"] == "valid_unseen" and s["trajectories"] == 12 and s["success_rate"] >= 0.75
    src = s["scene_sources"]
    assert src["unseen_floor_plans"] == [FLOOR_PLAN] and src["unseen_trajectories"] == 12
    assert src["layout"] and src["own_initial_state"] and not src["own_expert_route"]
    held = len(records(unseen_dir / "valid_unseen.jsonl.gz"))
    assert held > 12 and src["other_episodes"] == held - 1  # every trajectory of the floor plan but its own


def test_seen_floor_plans_keep_their_own_route(data_dir: Path) -> None:
    t = load_split(data_dir, "valid_seen", limit=1).trajectories[0]
    lib = SceneLibrary(data_dir)
    assert not lib.is_unseen(t.scene.floor_plan)
    assert lib.sources(t)["own_expert_route"] and not lib.sources(t)["unseen"]


@pytest.mark.parametrize("argv", [
    ["sim", "replay", "--split", "valid_unsen"],
    ["segment", "--method", "gold", "--split", "valid_unsen", "--out", "OUT"],
    ["data", "stats", "--split", "valid_unsen"],
])
def test_an_unknown_split_is_one_line_and_exit_2(argv: list[str], unseen_dir: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    argv = [str(tmp_path / "o.jsonl") if a == "OUT" else a for a in argv]
    assert main([*argv, "--data", str(unseen_dir)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "valid_unsen" in err[0] and str(unseen_dir) in err[0]
    assert "train, valid_unseen" in err[0]


def test_read_only_verbs_accept_valid_unseen(unseen_dir: Path, tmp_path: Path) -> None:
    assert main(["data", "stats", "--split", "valid_unseen", "--data", str(unseen_dir), "--json"]) == 0
    out = tmp_path / "gold.jsonl"
    assert main(["segment", "--method", "gold", "--split", "valid_unseen", "--data", str(unseen_dir),
                 "--out", str(out)]) == 0
    assert len(out.read_text().splitlines()) >= len(records(unseen_dir / "valid_unseen.jsonl.gz"))


def test_unseen_rules_open_the_start_hole_and_see_receptacles_by_their_contents(unseen_dir: Path) -> None:
    from sl3.sim.world import World

    lib = SceneLibrary(unseen_dir)
    opened = 0
    for t in load_split(unseen_dir, "valid_unseen").trajectories:
        scene = lib.for_trajectory(t)
        assert scene.unseen
        s = (grid_index(t.scene.init_pose.x), grid_index(t.scene.init_pose.z))
        nbrs = {(s[0] + 1, s[1]), (s[0] - 1, s[1]), (s[0], s[1] + 1), (s[0], s[1] - 1)}
        opened += nbrs <= scene.navigable
        w = World(scene, t, lib.constants)
        for o in w.objects:  # a static receptacle is seen where its initial contents rest
            if not o.static and o.parent is not None and w.objects[o.parent].static:
                assert np.min(np.abs(w.points_of(w.objects[o.parent]) - o.pos).sum(axis=1)) <= 0.05
    assert opened >= 1
    seen = SceneLibrary.from_trajectories(unseen_dir, [t]).for_trajectory(t)  # the seen way: no such points
    assert not seen.unseen
    w = World(seen, t, lib.constants)
    assert all(len(w.points_of(o)) == len(seen.statics[o.object_id].points) for o in w.objects if o.static)


def test_an_unseen_floor_plan_without_layout_files_rests_on_the_other_episodes(
        unseen_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = tmp_path / "nolayout"
    (d / "layouts").mkdir(parents=True)
    for name in ("train.jsonl.gz", "valid_unseen.jsonl.gz", "constants.json"):
        (d / name).symlink_to((unseen_dir / name).resolve())
    for f in (unseen_dir / "layouts").iterdir():
        if not f.name.startswith(FLOOR_PLAN + "-"):
            (d / "layouts" / f.name).symlink_to(f.resolve())
    assert main(["sim", "replay", "--split", "valid_unseen", "--data", str(d), "--limit", "5", "--workers", "1",
                 "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["trajectories"] == 5 and s["scene_sources"]["layout"] is False
    assert not s["scene_sources"]["own_expert_route"]
