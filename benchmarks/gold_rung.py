"""The rung "gold plan + planner + expert interactions" (sl3.evaluate.gold_rollout) on a split, for the
issue-12 planner ("target", sl3.sim.nav_target) and the planner before it ("visible",
sl3.sim.planner.plan_to_object) in the same run, with the geometry of the poses each planner's legs end
at (relative to the nearest visible instance of the class the next step acts on; compare with
benchmarks/expert_nav_poses.py on train).

usage: python benchmarks/gold_rung.py [--split valid_seen] [--limit N] [--planners target,visible] [--json]
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter

import numpy as np

from sl3.alfred.data import load_split
from sl3.alfred.paths import resolve_data_dir
from sl3.evaluate.gold_rollout import gold_episode
from sl3.evaluate.metrics import Rate
from sl3.sim.nav_target import NavTarget
from sl3.sim.scene import SceneLibrary
from sl3.sim.world import World

QS = (0.05, 0.25, 0.5, 0.75, 0.95)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--split", default="valid_seen")
    ap.add_argument("--data", default=None)
    ap.add_argument("--limit", type=int, default=None, help="N episodes evenly spaced over the split")
    ap.add_argument("--planners", default="target,visible")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    data = resolve_data_dir(args.data)
    trajs = load_split(data, args.split).trajectories
    if args.limit and args.limit < len(trajs):
        trajs = tuple(trajs[round(i * len(trajs) / args.limit)] for i in range(args.limit))
    lib = SceneLibrary(data)
    out: dict = {"split": args.split, "episodes": len(trajs)}
    for planner in args.planners.split(","):
        t0, rate, by_type, fails, legs = time.time(), Rate(), {}, Counter(), []

        def measure(w: World, target: NavTarget | None, legs: list = legs) -> None:
            if target is None:
                return
            v = w.view()
            seen = [o for o in w.objects if o.cls == target.acted_class and v.visible[o.idx]]
            if seen:
                o = min(seen, key=lambda o: float(v.dist[o.idx]))
                legs.append((float(v.dist[o.idx]), abs(float(v.bearing[o.idx])), float(v.elevation[o.idx]),
                             w.pose.horizon))  # fmt: skip
            else:
                legs.append(None)

        n_goal_at_start = 0
        for t in trajs:
            ep = gold_episode(World(lib.for_trajectory(t), t, lib.constants), t, planner, on_leg_end=measure)
            rate.add(ep.success)
            by_type.setdefault(t.task_type, Rate()).add(ep.success)
            n_goal_at_start += ep.goal_at_start
            if not ep.success:
                fails[ep.first_failure.split(":")[0].split(" ", 2)[-1] if ep.first_failure else "none refused"] += 1
        seen = [x for x in legs if x is not None]
        geo = {name: {f"q{round(q * 100):02d}": round(float(np.quantile([x[i] for x in seen], q)), 3) for q in QS}
               for i, name in enumerate(("dist", "abs_bearing", "elevation"))} if seen else {}  # fmt: skip
        out[planner] = {"success_rate": rate.to_json(), "goal_at_start": n_goal_at_start,
                        "by_task_type": {k: v.to_json() for k, v in sorted(by_type.items())},
                        "failures_by_first_refused_action": dict(fails.most_common()),
                        "legs": len(legs), "legs_acted_class_visible": len(seen), "leg_end": geo,
                        "leg_end_horizon": dict(sorted(Counter(x[3] for x in seen).items())),
                        "wall_s": round(time.time() - t0, 1)}  # fmt: skip
    if args.json:
        print(json.dumps(out))
    else:
        print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
