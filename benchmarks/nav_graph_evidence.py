"""How much do evaluated episodes lean on their own expert's route in the navigation graph?

    .venv/bin/python benchmarks/nav_graph_evidence.py [--split valid_seen] [--run RUN --limit 60]

The simulator's navigation graph (sl3.sim.scene) is the layout's points united with every point an
expert of that floor plan stood on, in every split but valid_unseen, and always with the evaluated
trajectory's own route (`SceneLibrary.for_trajectory`). The layouts miss points AI2-THOR accepted, so the
expert points are needed to replay experts; but they also open exactly the cells of the route the agent
is evaluated on. This script compares two graphs:

- `default`: as the simulator builds it;
- `train-only`: the layout plus the experts of ALFRED train only, and of the evaluated trajectory only
  its objects and its initial pose (not the cells its MoveAheads reached).

It prints the split's expert replay success under both and, with --run, the run's online subtask and
end-to-end figures under both (same trajectories, same model).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from sl3.alfred.data import load_split, read_records
from sl3.alfred.paths import resolve_data_dir
from sl3.alfred.records import Trajectory
from sl3.sim.replay import replay_all
from sl3.sim.scene import FloorPlanScene, SceneLibrary, build_scenes, grid_index, scenes_from_trajectories


class TrainOnlyScenes(SceneLibrary):
    """Floor plans from train's experts; an evaluated trajectory adds its objects and start cell only."""

    def _load(self) -> dict[str, FloorPlanScene]:
        if self._scenes is None:
            recs = (obj for _, obj, _ in read_records(self.data_dir / "train.jsonl.gz") if obj is not None)
            self._scenes = build_scenes(self.data_dir, recs)
        return self._scenes

    def for_trajectory(self, traj: Trajectory) -> FloorPlanScene:
        key = (traj.scene.floor_plan, traj.task_id)
        if key not in self._merged:
            base = self.get(traj.scene.floor_plan)
            if base is None:  # no train expert walked this floor plan: there is no train-only graph to compare
                raise SystemExit(f"{traj.task_id}: floor plan {traj.scene.floor_plan} has no train trajectories; "
                                 "use a split of seen floor plans (valid_seen)")
            own = scenes_from_trajectories(self.data_dir, [traj])[traj.scene.floor_plan]
            start = (grid_index(traj.scene.init_pose.x), grid_index(traj.scene.init_pose.z))
            merged = base.merged_with(own)
            self._merged[key] = FloorPlanScene(merged.floor_plan, base.navigable | {start}, merged.layout_points,
                                               merged.statics, merged.pickupable_classes, merged.task_ids)
        return self._merged[key]


def replay_rate(trajs: list[Trajectory], lib: SceneLibrary) -> dict[str, Any]:
    res = replay_all(trajs, lib, workers=1, keep_obs=False, progress=False)
    ok = sum(r.success for r in res)
    return {"success": round(ok / len(res), 4), "n": len(res)}


def online_figures(run: Path, split: str, data_dir: Path, limit: int, lib: SceneLibrary) -> dict[str, Any]:
    import torch

    from sl3.sim.env import AlfredEnv
    from sl3.evaluate import online
    from sl3.evaluate.agent import Agent
    from sl3.evaluate.runner import eval_demos, load_agent

    agent, _ = load_agent(run)
    demos = eval_demos(data_dir, split, limit, False)
    env = AlfredEnv(data_dir, scenes=lib, max_steps=1000)
    with torch.no_grad():
        sub = online.online_subtasks(agent, env, demos)
        trajs, goals = [d.trajectory for d in demos], [d.goal for d in demos]
        e2e = online.end_to_end(agent, env, trajs, goals)
        planner = Agent(agent.policy, use_planner=True)
        e2e_p = None if agent.policy.flat else online.end_to_end(planner, env, trajs, goals)
    return {"online_type_mean": sub["type_mean"], "online_pooled": sub["mean"],
            "GoTo": sub["by_type"].get("GoTo"), "skipped_expert_prefix_failed": sub["skipped_expert_prefix_failed"],
            "end_to_end": e2e["success_rate"], "end_to_end_planner": None if e2e_p is None else e2e_p["success_rate"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=None)
    ap.add_argument("--split", default="valid_seen")
    ap.add_argument("--run", type=Path, default=None, help="a trained run: also compare its online figures")
    ap.add_argument("--limit", type=int, default=60, help="trajectories for the online comparison")
    args = ap.parse_args()
    if args.split == "valid_unseen":
        raise SystemExit("valid_unseen is held out")
    data_dir = resolve_data_dir(args.data)
    trajs = list(load_split(data_dir, args.split).trajectories)
    libs = {"default": SceneLibrary(data_dir), "train-only": TrainOnlyScenes(data_dir)}
    out: dict[str, Any] = {}
    for name, lib in libs.items():
        t0 = time.time()
        out[name] = {"replay": replay_rate(trajs, lib)}
        if args.run is not None:
            out[name].update(online_figures(args.run, args.split, data_dir, args.limit, lib))
        out[name]["wall_s"] = round(time.time() - t0, 1)
        print(f"{name:>10}: {json.dumps(out[name])}", flush=True)


if __name__ == "__main__":
    main()
