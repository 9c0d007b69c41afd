"""Where the target of each "Go to" step is when the step starts (issue 12, why the object memory): on a
run's own dev demonstrations (train floor plans the run held out; never an evaluation split), after the
expert prefix up to each GotoLocation subtask, is the object ALFRED's GoTo test looks for (the next
subgoal's, its receptacle where it is held, its closed container: `sl3.sim.tasks.goto_object`) in view, in the far rows, or only in what the agent saw
earlier in the episode (`World.seen`, what the object memory lists)? Needs no trained model.

usage: python benchmarks/goto_targets.py --run RUN [--limit 150] [--data DIR]
"""

from __future__ import annotations

import argparse
from collections import Counter

from sl3.alfred.paths import resolve_data_dir
from sl3.domain.registry import make as make_domain
from sl3.sim import observation as ob
from sl3.sim.tasks import goto_object, goto_target_pose

from goto_failures import dev_trajectories  # the sibling benchmark: the same dev trajectories


def count(run: str, data: str, limit: int) -> Counter[str]:
    domain = make_domain("alfred", data_dir=data, object_memory=True)
    env = domain.make_env(max_steps=1000)
    c: Counter[str] = Counter()
    for d in dev_trajectories(domain, run, limit):
        cuts, sgs = [0, *d.gold_boundaries], d.trajectory.subgoals
        for k, sg in enumerate(sgs):
            if sg.action != "GotoLocation" or goto_target_pose(sg) is None or k + 1 >= len(sgs):
                continue
            try:
                env.reset(options={"trajectory": d.trajectory, "expert_steps": cuts[k]})
            except Exception:  # noqa: BLE001 - the expert prefix fails in our simulator: not scored online either
                c["prefix failed"] += 1
                continue
            w = env.world
            target = goto_object(w, sgs, k)
            if target is None:
                c["target unresolved"] += 1
                continue
            near, rest = ob.listed_order(w)
            far = rest[: len(ob.far_order(w, len(near)))]
            c["subtasks"] += 1
            c["first Go to of the episode"] += k == 0
            c["target in view"] += target.idx in near
            c["target in the far rows"] += target.idx in far
            c["its class listed (any instance)"] += target.cls in {w.objects[i].cls for i in near + far}
            c["target seen earlier or now (object memory)"] += target.idx in w.seen
            c["target listed with the object memory"] += target.idx in near + rest
    return c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True, help="a run directory (its manifest names the dev demos)")
    ap.add_argument("--data", default=None)
    ap.add_argument("--limit", type=int, default=150, help="dev trajectories, evenly spaced")
    args = ap.parse_args()
    c = count(args.run, str(resolve_data_dir(args.data)), args.limit)
    n = c["subtasks"]
    for key, v in c.items():
        print(f"{key}: {v}" + (f" ({100 * v / n:.1f}%)" if key != "subtasks" and n else ""))


if __name__ == "__main__":
    main()
