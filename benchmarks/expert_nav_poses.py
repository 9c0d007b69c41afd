"""Where ALFRED's experts end their navigation legs, relative to the object the next subgoal acts on.

Replays expert trajectories of a split (train only: the planner's targets are fitted on it) in the
symbolic simulator and, at the last pose of every GotoLocation leg, measures the object the next subgoal
interacts with (its receptacle for PutObject, the appliance for Heat/Cool/Clean, else its object): the
horizontal distance, bearing and elevation of its nearest in-view point (sl3.sim.world.World.view) and
the camera horizon. Prints quantiles (overall and per next-subgoal type) and writes them as JSON.
The planner's constants (sl3.sim.nav_target) come from this script's figures.

usage: python benchmarks/expert_nav_poses.py [--split train] [--limit N] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
from collections import Counter, defaultdict

import numpy as np

from sl3.alfred.data import load_split
from sl3.alfred.paths import resolve_data_dir
from sl3.sim.actions import to_act
from sl3.sim.scene import SceneLibrary
from sl3.sim.world import World

QS = (0.01, 0.05, 0.1, 0.25, 0.5, 0.75, 0.9, 0.95, 0.99)


def target_id(sg) -> str | None:  # noqa: ANN001
    """The objectId the subgoal's first interaction is about (measurement only: train's expert ids)."""
    pa = sg.planner_action
    ref = pa.get("receptacleObjectId") if sg.action == "PutObject" else pa.get("objectId")
    return ref if isinstance(ref, str) else None


def leg_ends(world: World, traj) -> list[dict]:  # noqa: ANN001
    """Replay traj; one record per GotoLocation leg, taken at the pose where the leg ends."""
    sgs, acts, out = traj.subgoals, traj.low_actions, []
    for i, a in enumerate(acts):
        prev = acts[i - 1].high_idx if i else None
        if prev is not None and a.high_idx != prev and sgs[prev].action == "GotoLocation":
            nxt = sgs[a.high_idx]
            o = world.resolve(target_id(nxt)) if target_id(nxt) else None
            if o is not None:
                v, p = world.view(), world.pose
                out.append({"next": nxt.action, "cls": o.cls, "static": o.static, "visible": bool(v.visible[o.idx]),
                            "dist": float(v.dist[o.idx]), "bearing": float(v.bearing[o.idx]),
                            "elevation": float(v.elevation[o.idx]), "horizon": p.horizon})  # fmt: skip
        if not world.apply(to_act(a))[0]:
            break
    return out


def quantiles(xs: list[float]) -> dict[str, float]:
    return {f"q{round(q * 100):02d}": round(float(np.quantile(xs, q)), 3) for q in QS} if xs else {}


def summary(recs: list[dict]) -> dict:
    return {
        "n": len(recs),
        "visible": round(sum(r["visible"] for r in recs) / max(1, len(recs)), 4),
        "dist": quantiles([r["dist"] for r in recs]),
        "abs_bearing": quantiles([abs(r["bearing"]) for r in recs]),
        "elevation": quantiles([r["elevation"] for r in recs]),
        "horizon": dict(sorted(Counter(r["horizon"] for r in recs).items())),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--split", default="train")
    ap.add_argument("--data", default=None)
    ap.add_argument("--limit", type=int, default=None, help="N trajectories evenly spaced over the split")
    ap.add_argument("--out", default=None, help="write the distributions as JSON here")
    args = ap.parse_args()
    if args.split != "train":
        print("note: the planner's constants must be fitted on train only")
    data = resolve_data_dir(args.data)
    trajs = load_split(data, args.split).trajectories
    if args.limit:
        trajs = tuple(trajs[int(k)] for k in np.linspace(0, len(trajs) - 1, args.limit).round())
    lib = SceneLibrary(data)
    recs: list[dict] = []
    for t in trajs:
        recs.extend(leg_ends(World(lib.for_trajectory(t), t, lib.constants), t))
    by_next: dict[str, list[dict]] = defaultdict(list)
    for r in recs:
        by_next[r["next"]].append(r)
    # elevation of the object by horizon: does the expert tilt so the object sits near the view centre?
    result = {"split": args.split, "trajectories": len(trajs), "all": summary(recs),
              "by_next_subgoal": {k: summary(v) for k, v in sorted(by_next.items())},
              "static": summary([r for r in recs if r["static"]]),
              "pickupable": summary([r for r in recs if not r["static"]])}  # fmt: skip
    print(json.dumps(result, indent=1))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
