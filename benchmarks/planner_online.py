"""(SL)^3+planner's navigation through the online protocols with everything else gold: pi_C gives the gold
(navigation-abstracted) step texts, pi_E replays the expert's class-level actions of each interaction
step, and `sl3.evaluate.planner_steps.planner_goto` executes the "Go to the X" steps, aimed at the next step's
text. Prints end-to-end success (the planner asks for the controller's next step before navigating) and
GoTo subtask success under ALFRED's test (teacher-forced, the next gold text), for the issue-12 planner
and, in the same run, the planner before it (first pose seeing an X: `plan_to_target` disabled, so
`planner_goto` falls back to `sl3.sim.planner.plan_to_object`).

usage: python benchmarks/planner_online.py [--split valid_seen] [--limit 60] [--json]
"""

from __future__ import annotations

import argparse
import json
from typing import Any
from unittest import mock

from sl3.alfred.paths import resolve_data_dir
from sl3.evaluate.agent import Agent
from sl3.evaluate.oracles import ExpertInteractions, GoldController
from sl3.evaluate.online import end_to_end, online_subtasks
from sl3.evaluate.runner import eval_demos
from sl3.policies.sl3 import SL3Policy
from sl3.sim.env import AlfredEnv


def run(env: AlfredEnv, demos: list[Any]) -> dict[str, Any]:
    solved = n = goto_ok = goto_n = 0
    for d in demos:
        agent = Agent(SL3Policy(GoldController(d.descriptions), ExpertInteractions(d)), use_planner=True)
        e2e = end_to_end(agent, env, [d.trajectory], [d.goal])
        if not e2e["skipped_goal_at_start"]:
            n += 1
            solved += e2e["episodes"][0]["success"]
        agent = Agent(SL3Policy(GoldController(d.descriptions), ExpertInteractions(d)), use_planner=True)
        g = online_subtasks(agent, env, [d])["by_type"].get("GoTo")
        if g:
            goto_ok += round(g["rate"] * g["n"])
            goto_n += g["n"]
    return {"end_to_end": {"rate": solved / max(1, n), "n": n},
            "goto_alfred_test": {"rate": goto_ok / max(1, goto_n), "n": goto_n}}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--split", default="valid_seen")
    ap.add_argument("--data", default=None)
    ap.add_argument("--limit", type=int, default=60)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    data = resolve_data_dir(args.data)
    env = AlfredEnv(data, max_steps=1000)
    demos = eval_demos(data, args.split, args.limit, False)
    out = {"split": args.split, "demos": len(demos), "target": run(env, demos)}
    with mock.patch("sl3.sim.nav_target.plan_to_target", lambda *a, **k: None):
        out["visible"] = run(env, demos)
    print(json.dumps(out) if args.json else json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
