"""Figures of one split: `sl3 data stats`."""

from __future__ import annotations

import statistics
from collections import Counter
from typing import Any

from sl3.alfred.data import LoadResult
from sl3.alfred.demos import build_demonstrations


def split_stats(result: LoadResult, split: str) -> dict[str, Any]:
    trajs = result.trajectories
    lengths = [len(t.low_actions) for t in trajs]
    subgoals: Counter[str] = Counter(s.action for t in trajs for s in t.high_pddl)
    tasks: Counter[str] = Counter(t.task_type for t in trajs)
    return {
        "split": split,
        "trajectories": len(trajs),
        "demonstrations": len(build_demonstrations(trajs)),
        "actions": {
            "mean": round(statistics.fmean(lengths), 2) if lengths else 0.0,
            "median": statistics.median(lengths) if lengths else 0,
            "max": max(lengths) if lengths else 0,
        },
        "subgoal_types": dict(subgoals.most_common()),
        "task_types": dict(tasks.most_common()),
        "floor_plans": len({t.scene.floor_plan for t in trajs}),
        "skipped": dict(result.skipped.most_common()),
    }


def render_stats(s: dict[str, Any]) -> str:
    lines = [
        f"split            {s['split']}",
        f"trajectories     {s['trajectories']:,}",
        f"demonstrations   {s['demonstrations']:,}  (trajectory, annotation) pairs",
        f"floor plans      {s['floor_plans']}",
        f"actions/traj     mean {s['actions']['mean']:.1f}  median {s['actions']['median']}  max {s['actions']['max']}",
        "subgoal types",
    ]
    lines += [f"  {k:<16} {v:>7,}" for k, v in s["subgoal_types"].items()]
    lines.append("task types")
    lines += [f"  {k:<36} {v:>6,}" for k, v in s["task_types"].items()]
    lines.append("skipped (by reason)" + ("" if s["skipped"] else ": none"))
    lines += [f"  {k:<24} {v:>6,}" for k, v in s["skipped"].items()]
    return "\n".join(lines)
