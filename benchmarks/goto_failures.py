"""Why pi_E's "Go to" steps fail ALFRED's GoTo test (issue 12: online GoTo >= 13%), on a trained run's own
dev demonstrations (train floor plans the run held out of training; never valid_seen or valid_unseen, so
what this finds can steer the method without tuning on an evaluation split).

For each GotoLocation subtask, as in the online protocol (the expert acts up to the subtask, then pi_E runs
pi_C's step for it, teacher-forced on the gold plan prefix, grounded, ALFRED's 10-refusal limit, 100 steps),
it records how the rollout ended (success / STOP / refusal limit / step limit) and the shortest number of
navigation actions from the agent's pose to the subgoal's target pose: at the start, at best during the
rollout, at the end; and whether the next subgoal's object was in view at the end.

usage: python benchmarks/goto_failures.py --run RUN [--limit 150] [--stop-gate] [--until step|plan] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import Counter, defaultdict, deque
from typing import Any

import torch

from sl3.alfred.paths import resolve_data_dir
from sl3.domain.registry import make as make_domain
from sl3.evaluate.agent import run_executor
from sl3.evaluate.online import continue_plan
from sl3.evaluate.runner import load_agent
from sl3.sim.geometry import AgentPose
from sl3.sim.planner import successors
from sl3.sim.tasks import alfred_goto_satisfied, goto_target_pose
from sl3.train.manifest import Manifest

FAR = 999  # a pose from which the target pose cannot be reached


def distances_to(world: Any, goal: tuple[int, int, int, int]) -> dict[Any, int]:
    """Navigation actions from every pose reachable from the agent's to `goal` (a BFS over the reversed
    pose graph, once per subtask; poses that cannot reach it are absent)."""
    nav = world.scene.navigable
    preds: dict[Any, list[Any]] = defaultdict(list)
    seen, queue = {world.pose}, deque([world.pose])
    while queue:
        p = queue.popleft()
        for _, q in successors(p, nav):
            preds[q].append(p)
            if q not in seen:
                seen.add(q)
                queue.append(q)
    want = AgentPose(*goal)
    dist, queue = {want: 0}, deque([want])
    while queue:
        q = queue.popleft()
        for p in preds[q]:
            if p not in dist:
                dist[p] = dist[q] + 1
                queue.append(p)
    return dist


def dev_trajectories(domain: Any, run: str, limit: int) -> list[Any]:
    """One demonstration per dev trajectory of the run (one annotation each, as the evaluation does), at
    most `limit` of them, evenly spaced."""
    dev_ids = set(Manifest.load(f"{run}/manifest.json").dev)
    seen: set[str] = set()
    demos = [d for d in domain.demonstrations("train") if d.demo_id in dev_ids
             and not (d.trajectory.task_id in seen or seen.add(d.trajectory.task_id))]
    return demos if limit >= len(demos) else [demos[round(i * len(demos) / limit)] for i in range(limit)]


def diagnose(run: str, data: str | None, limit: int, stop_gate: bool = False, until: str = "step") -> dict[str, Any]:
    agent, cfg = load_agent(run, data=data)
    agent.stop_gate = stop_gate
    domain = make_domain(cfg.data.domain, **cfg.data.domain_settings(data))
    demos = dev_trajectories(domain, run, limit)
    env = domain.make_env(max_steps=1000)
    rows: list[dict[str, Any]] = []
    for d in demos:
        cuts = [0, *d.gold_boundaries]
        subgoals = d.trajectory.subgoals
        for k, sg in enumerate(subgoals):
            goal = goto_target_pose(sg)
            if sg.action != "GotoLocation" or goal is None:
                continue
            try:
                obs, _ = env.reset(options={"trajectory": d.trajectory, "expert_steps": cuts[k]})
            except Exception:  # noqa: BLE001 - the expert prefix fails in our simulator: not scored online either
                continue
            dist = distances_to(env.world, goal)
            start = dist.get(env.world.pose, FAR)
            track = {"ok": False, "best": start}

            def check(info: dict[str, Any], k: int = k, track: dict = track, dist: dict = dist,
                      subgoals: Any = subgoals) -> bool:
                track["best"] = min(track["best"], dist.get(env.world.pose, FAR))
                track["ok"] = track["ok"] or alfred_goto_satisfied(env.world, subgoals, k)
                return track["ok"]

            desc = agent.step_description(d, k)
            state = agent.policy.start_executor(desc, None, ())
            roll, obs = run_executor(agent.executor, env, obs, desc, 100, on_step=check, max_fails=10, state=state,
                                     grounded=agent.grounded, stop_in_view=agent.stop_classes(desc))
            first_ok = track["ok"]
            if until == "plan" and not first_ok:
                roll = continue_plan(agent, env, obs, d, [*d.descriptions[:k], desc], roll, 100, 10, check)
            end = dist.get(env.world.pose, FAR)
            ended = ("success" if first_ok else "success on a later step" if track["ok"] else
                     "STOP" if roll.stopped else "refusal limit" if roll.failed >= 10 else "step limit")
            rows.append({"ended": ended, "start": start, "best": min(track["best"], end), "end": end,
                         "expert_steps": cuts[k + 1] - cuts[k] if k + 1 < len(cuts) else None,
                         "steps": roll.steps, "refused": roll.failed, "description": desc})
    return summarise(rows)


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    def med(xs: list[float]) -> float | None:
        return statistics.median(xs) if xs else None

    fails = [r for r in rows if not r["ended"].startswith("success")]
    return {"subtasks": len(rows), "success": sum(r["ended"].startswith("success") for r in rows),
            "ended": dict(Counter(r["ended"] for r in rows).most_common()),
            "failed_median": {k: med([r[k] for r in fails if r[k] is not None])
                              for k in ("start", "best", "end", "expert_steps", "steps", "refused")},
            "failed_came_within_2": sum(r["best"] <= 2 for r in fails),
            "failed_moved_away": sum(r["end"] > r["start"] for r in fails),
            "failed_never_closer": sum(r["best"] >= r["start"] for r in fails),
            "rows": rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True)
    ap.add_argument("--data", default=None)
    ap.add_argument("--limit", type=int, default=150, help="dev trajectories, evenly spaced")
    ap.add_argument("--stop-gate", action="store_true", help="pi_E may STOP a Go-to step only with its target in view")
    ap.add_argument("--until", choices=["step", "plan"], default="step",
                    help="end each rollout at pi_E's first STOP, or go on with pi_C's next steps (sl3 evaluate "
                         "--online-until)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    with torch.no_grad():
        out = diagnose(args.run, str(resolve_data_dir(args.data)), args.limit, args.stop_gate, args.until)
    if args.json:
        print(json.dumps(out, indent=1))
        return
    print(f"GoTo subtasks: {out['subtasks']}, ALFRED's test passed: {out['success']}")
    print("ended:", out["ended"])
    print("failed, median nav actions to the target pose:", out["failed_median"])
    for k in ("failed_came_within_2", "failed_moved_away", "failed_never_closer"):
        print(f"{k}: {out[k]} of {out['subtasks'] - out['success']}")


if __name__ == "__main__":
    main()
