"""Online evaluation in the simulator (docs/design.md §5; paper Table 2).

- subtask success (Table 2a's protocol): the expert acts up to subtask k, then the agent (pi_C's description
  for step k, teacher-forced on the gold plan prefix, executed by pi_E) acts until STOP, a step limit or
  its `max_fails`-th refused action; success if the subtask's condition holds at some step of the rollout
  (ALFRED's subgoal evaluation). A flat executor (`Policy.forces_prefix`) is first forced on the expert's
  actions and observations so far, as ALFRED runs the expert prefix through its model;
- end-to-end success (Table 2b): from the initial state with only the goal text, pi_C plans step by step on
  its own previous steps, pi_E (or, for navigation steps, the shortest-path planner) executes each, until
  pi_C ends the plan, 1,000 steps, or the episode's `max_fails`-th refused action; success if the goal holds.

`max_fails` = 10 is ALFRED's own evaluation rule (its eval scripts' `--max_fails 10`): an agent stuck
against a wall or retrying an impossible interaction ends its episode instead of burning 1,000 steps.
`max_fails=None` turns the rule off.
"""

from __future__ import annotations

import sys
from typing import Any, Sequence

from tqdm.auto import tqdm

from sl3.alfred.demos import Demonstration
from sl3.alfred.records import Trajectory
from sl3.domain import Observations
from sl3.evaluate.agent import Agent, expert_observations, run_executor
from sl3.evaluate.metrics import Rate, summarise_by_type

MAX_FAILS = 10  # ALFRED's evaluation: an episode ends at its 10th refused action
MAX_PLAN_LEN = 20  # plan steps of one end-to-end episode


def online_subtasks(agent: Agent, env: Any, demos: Sequence[Demonstration], max_steps: int = 100,
                    max_fails: int | None = MAX_FAILS, goto_rule: str = "alfred") -> dict[str, Any]:
    """Table 2a's protocol. goto_rule: "alfred" scores GotoLocation with ALFRED's own test (the next
    subgoal's object visible, within 2 actions of the planner's target pose), "visible" with any instance
    of the target class in view, which an agent that does nothing meets for 23% of valid_seen's GoTo
    subtasks (docs/evaluation.md)."""
    from sl3.sim.tasks import alfred_goto_satisfied, subgoal_satisfied

    from sl3.errors import UsageError

    if goto_rule not in ("alfred", "visible"):
        raise ValueError(f"goto_rule must be 'alfred' or 'visible', got {goto_rule!r}")

    def satisfied(d: Demonstration, k: int) -> bool:
        sg = d.trajectory.subgoals[k]
        if sg.action == "GotoLocation" and goto_rule == "alfred":
            return alfred_goto_satisfied(env.world, d.trajectory.subgoals, k)
        return subgoal_satisfied(env.world, sg)

    results: list[tuple[str, bool]] = []
    skipped = 0
    for d in tqdm(demos, desc="online subtasks", file=sys.stderr, unit="demo"):
        cuts = [0, *d.gold_boundaries]
        # a flat executor continues the task where the expert stopped: it is forced on the prefix first
        seen = expert_observations(env, d.trajectory) if agent.policy.forces_prefix else None
        for k, sg in enumerate(d.trajectory.subgoals):
            try:
                obs, _ = env.reset(options={"trajectory": d.trajectory, "expert_steps": cuts[k]})
            except UsageError:
                # the expert's own prefix fails in our simulator (about 1% of trajectories, see
                # docs/simulator.md): there is no state to hand over, so the subtask is not scored
                skipped += 1
                continue
            desc = agent.step_description(d, k)
            if agent.is_planner_step(desc):
                # the planner is aimed at the next gold step's object (teacher forcing, as for pi_C)
                ok, _ = _planner_goto(env, desc, d.descriptions[k + 1] if k + 1 < len(d.descriptions) else None,
                                      d.descriptions[:k])
                results.append((sg.action, ok and satisfied(d, k)))
                continue
            reached = {"ok": False}

            def check(info: dict[str, Any], d=d, k=k, reached=reached) -> bool:  # noqa: ANN001
                reached["ok"] = reached["ok"] or satisfied(d, k)
                return reached["ok"]

            prefix = (Observations.stack(seen[:cuts[k]]), d.actions[:cuts[k]]) if seen and cuts[k] else (None, ())
            state = agent.policy.start_executor(desc, *prefix)
            run_executor(agent.executor, env, obs, desc, max_steps, on_step=check, max_fails=max_fails, state=state)
            results.append((sg.action, reached["ok"]))
    out = summarise_by_type(results)
    out["skipped_expert_prefix_failed"] = skipped
    out["max_steps"], out["max_fails"], out["goto_rule"] = max_steps, max_fails, goto_rule
    return out


def _planner_goto(env: Any, description: str, next_description: str | None = None,
                  plan: Sequence[str] = ()) -> tuple[bool, int]:
    """Execute a "Find the X" / "Go to the X" step with the planner of paper §4 (ground-truth map and
    object positions, sl3.sim.nav_target): it goes to an expert-like pose from which the NEXT step's
    first interaction is legal. The next step is read from `next_description` (its verb and the classes it
    names); `plan` (the steps so far) gives the earlier puts ("slice the apple" after "put the apple in the
    pot" means that apple). Without a parsable next step the planner goes to see an X at an expert-like
    pose; where no such pose is legal, to the first pose that sees an X (sl3.sim.planner.plan_to_object).

    Returns (reached, actions the simulator refused)."""
    from sl3.sim.nav_target import make_target, plan_to_target
    from sl3.sim.planner import plan_to_object
    from sl3.evaluate.skills import mentioned_objects, parse_skill

    skill = parse_skill(description)
    if skill is None or skill.object_class is None:
        return False, 0
    location = skill.object_class
    nxt = parse_skill(next_description) if next_description else None
    path = None
    if nxt is not None and nxt.object_class is not None and nxt.kind != "GotoLocation":
        # a put happens where the navigation step goes: free text often names the receptacle first ("open
        # the drawer and place the CD inside"), so the parsed classes' order cannot tell which is which
        obj = nxt.object_class
        if nxt.kind == "PutObject" and obj == location:
            named = [c for c in mentioned_objects(next_description or "") if c != location]
            obj = named[0] if named else obj
        path = plan_to_target(env.world, make_target(nxt.kind, obj, location, _plan_puts(plan)))
    if path is None:  # no next step, or none of its classes can be acted on: see the X, as an expert would
        path = plan_to_target(env.world, make_target(None, location))
    if path is None:
        path = plan_to_object(env.world, location)
    if path is None:
        return False, 0
    for a in path:
        _, _, _, _, info = env.step(a)
        if not info["success"]:
            return False, 1
    return True, 0


def _plan_puts(plan: Sequence[str]) -> list[tuple[str, str]]:
    """(object class, receptacle class) of the plan's "put the X in the Y" steps, in order."""
    from sl3.evaluate.skills import mentioned_objects, parse_skill

    out = []
    for i, step in enumerate(plan):
        sk = parse_skill(step)
        if sk is None or sk.kind != "PutObject" or sk.object_class is None:
            continue
        # the receptacle: where the navigation step before it went, else the other class the step names
        before = parse_skill(plan[i - 1]) if i else None
        rec = before.object_class if before is not None and before.kind == "GotoLocation" else None
        rec = rec or next((c for c in mentioned_objects(step) if c != sk.object_class), None)
        if rec is not None and rec != sk.object_class:
            out.append((sk.object_class, rec))
    return out


def end_to_end(agent: Agent, env: Any, trajectories: Sequence[Trajectory], goals: Sequence[str],
               max_steps: int = 1000, max_subtask_steps: int = 100, max_fails: int | None = MAX_FAILS
               ) -> dict[str, Any]:
    """Task success rate from the goal text alone (paper Table 2b).

    Episodes whose goal already holds in the initial state are not scored and are counted under
    `skipped_goal_at_start`: ALFRED's tasks are generated so that the expert has something to do, so
    this is our simulator's reconstruction being wrong (e.g. geometric initial containment puts some
    knife on some side table), and any policy would "succeed" there (3 of valid_seen's 251 episodes,
    54 of train's 6,574).
    """
    from sl3.sim.tasks import goal_satisfied

    rate = Rate()
    by_type: dict[str, Rate] = {}
    episodes = []
    skipped = 0
    for traj, goal in tqdm(list(zip(trajectories, goals)), desc="end-to-end", file=sys.stderr, unit="episode"):
        obs, info = env.reset(options={"trajectory": traj})
        if info["goal_satisfied"]:
            skipped += 1
            continue
        steps = 0
        fails = 0
        plan: list[str] = []
        done = False
        pending: str | None = None  # the controller's next step, asked for before a planner step
        for _ in range(MAX_PLAN_LEN):
            desc = pending if pending is not None else agent.policy.next_description(goal, plan)
            pending = None
            if desc is None:
                break
            plan.append(desc)
            if agent.is_planner_step(desc):
                # the planner goes where the controller's next step can be done, so ask for that step first
                # (greedy, so asking again after navigating would give the same one)
                pending = agent.policy.next_description(goal, plan)
                fails += _planner_goto(env, desc, pending, plan[:-1])[1]
                obs = env._obs()
                steps = env.steps
            else:
                budget = min(max_steps if agent.policy.flat else max_subtask_steps, max_steps - steps)
                roll, obs = run_executor(agent.executor, env, obs, desc, budget,
                                         on_step=lambda i: bool(i["goal_satisfied"]),
                                         max_fails=None if max_fails is None else max_fails - fails)
                steps = env.steps
                fails += roll.failed
            done = goal_satisfied(env.world)
            if done or steps >= max_steps or (max_fails is not None and fails >= max_fails):
                break
        rate.add(done)
        by_type.setdefault(traj.task_type, Rate()).add(done)
        episodes.append({"task_id": traj.task_id, "success": done, "steps": steps, "failed_actions": fails,
                         "plan": plan})
    return {"success_rate": rate.to_json(), "skipped_goal_at_start": skipped, "max_steps": max_steps,
            "max_fails": max_fails, "by_task_type": {k: v.to_json() for k, v in sorted(by_type.items())},
            "episodes": episodes}
