"""Online evaluation in the simulator (docs/design.md §5; paper Table 2).

- subtask success (Table 2a's protocol): the expert acts up to subtask k, then the agent (pi_C's description
  for step k, teacher-forced on the gold plan prefix, executed by pi_E; after pi_E's STOP, pi_C's next
  steps, `continue_plan`) acts until it ends its plan, a step limit or its `max_fails`-th refused action;
  success if the subtask's condition holds at some step of the rollout (ALFRED's subgoal evaluation). A flat executor (`Policy.forces_prefix`) is first forced on the expert's
  actions and observations so far, as ALFRED runs the expert prefix through its model;
- end-to-end success (Table 2b): from the initial state with only the goal text, pi_C plans step by step on
  its own previous steps, pi_E (or, for navigation steps, the shortest-path planner) executes each, until
  pi_C ends the plan, 1,000 steps, or the episode's `max_fails`-th refused action; success if the goal holds.

`max_fails` = 10 is ALFRED's own evaluation rule (its eval scripts' `--max_fails 10`): an agent stuck
against a wall or retrying an impossible interaction ends its episode instead of burning 1,000 steps.
`max_fails=None` turns the rule off.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

from sl3.alfred.demos import Demonstration
from sl3.alfred.records import Trajectory
from sl3.interface import Observations
from sl3.evaluate.agent import MAX_FAILS, MAX_SUBTASK_STEPS, Agent, Rollout, expert_observations, run_executor
from sl3.evaluate.metrics import summarise_by_type
from sl3.evaluate.planner_steps import planner_goto
from sl3.logs import progress


def online_subtasks(agent: Agent, env: Any, demos: Sequence[Demonstration], max_steps: int = MAX_SUBTASK_STEPS,
                    max_fails: int | None = MAX_FAILS) -> dict[str, Any]:
    """Table 2a's protocol. A GotoLocation subtask is scored with ALFRED's own test (the next subgoal's
    object visible, within 2 actions of the planner's target pose; an agent that does nothing meets the
    lenient "any instance in view" for 23% of valid_seen's GoTo subtasks, docs/evaluation.md), every other
    subtask by its subgoal's condition. A hierarchical agent's rollout ends where the agent itself stops
    (`continue_plan`); max_steps and max_fails count over the whole rollout."""
    from sl3.sim.tasks import alfred_goto_satisfied, subgoal_satisfied

    from sl3.errors import UsageError

    def satisfied(d: Demonstration, k: int) -> bool:
        sg = d.trajectory.subgoals[k]
        if sg.action == "GotoLocation":
            return alfred_goto_satisfied(env.world, d.trajectory.subgoals, k)
        return subgoal_satisfied(env.world, sg)

    results: list[tuple[str, bool]] = []
    skipped = 0
    for d in progress(demos, desc="online subtasks", unit="demo"):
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
                ok, _ = planner_goto(env, desc, d.descriptions[k + 1] if k + 1 < len(d.descriptions) else None,
                                      d.descriptions[:k])
                results.append((sg.action, ok and satisfied(d, k)))
                continue
            reached = {"ok": False}

            def check(info: dict[str, Any], d=d, k=k, reached=reached) -> bool:  # noqa: ANN001
                reached["ok"] = reached["ok"] or satisfied(d, k)
                return reached["ok"]

            prefix = (Observations.stack(seen[:cuts[k]]), d.actions[:cuts[k]]) if seen and cuts[k] else (None, ())
            state = agent.policy.start_executor(desc, *prefix)
            first, obs = run_executor(agent.executor, env, obs, desc, max_steps, on_step=check, max_fails=max_fails,
                                      state=state, grounded=agent.grounded)
            plan = [*d.descriptions[:k], desc]
            first, obs = retry_navigation(agent, env, obs, d, plan, first, max_steps, max_fails, check)
            if not reached["ok"]:
                continue_plan(agent, env, obs, d, plan, first, max_steps, max_fails, check)
            results.append((sg.action, reached["ok"]))
    out = summarise_by_type(results)
    out["skipped_expert_prefix_failed"] = skipped
    out["max_steps"], out["max_fails"] = max_steps, max_fails
    return out


def continue_plan(agent: Agent, env: Any, obs: dict[str, Any], d: Demonstration, plan: list[str], first: Rollout,
                  max_steps: int, max_fails: int | None, on_step: Callable[[dict[str, Any]], bool]) -> Rollout:
    """After pi_E's STOP on the last step of `plan` (the gold steps before subtask k, then the agent's step
    k), the agent goes on as in its own episode: pi_C's next step on its plan so far (with
    `descriptions="gold"`, the next human step), executed by pi_E, until the plan ends, a planner step
    (the planner belongs to the end-to-end protocol), `max_steps` actions or `max_fails` refusals counted
    from the subtask's start, or `on_step` holding.

    This is the end of ALFRED's subgoal evaluation loop (its eval_subgoals acts until the model's own STOP
    or a limit, checking the subgoal after every action), and the one the flat baselines already get: their
    one step is the whole task, so their rollout goes on past the subtask's end (docs/evaluation.md,
    "Online subtasks"). A hierarchical agent's own STOP is its controller's end of plan; pi_E's STOP only
    hands control back to pi_C (paper §2).

    Returns the whole rollout from the subtask's start: every action, every refusal, and `stopped` where
    the last step executed ended with pi_E's STOP (the plan ran out or reached a planner step)."""
    rollout, acts = first, list(first.actions)
    fails = first.failed
    for _ in range(0 if agent.policy.flat else agent.max_plan_len - len(plan)):  # as an end-to-end plan
        if not rollout.stopped or len(acts) >= max_steps or (max_fails is not None and fails >= max_fails):
            break
        nxt = agent.next_description(d, plan)
        if nxt is None or agent.is_planner_step(nxt):
            break
        plan.append(nxt)
        rollout, obs = run_executor(agent.executor, env, obs, nxt, max_steps - len(acts), on_step=on_step,
                                    max_fails=None if max_fails is None else max_fails - fails,
                                    state=agent.policy.start_executor(nxt), grounded=agent.grounded)
        rollout, obs = retry_navigation(agent, env, obs, d, plan, rollout, max_steps - len(acts),
                                        None if max_fails is None else max_fails - fails, on_step)
        acts += rollout.actions
        fails += rollout.failed
    return Rollout(acts, fails, rollout.stopped, len(acts))


def retry_navigation(agent: Agent, env: Any, obs: dict[str, Any], d: Demonstration, plan: list[str], rollout: Rollout,
                     max_steps: int, max_fails: int | None, on_step: Callable[[dict[str, Any]], bool]
                     ) -> tuple[Rollout, dict[str, Any]]:
    """The last step of `plan` again, up to `agent.nav_retries` times, while it is a navigation step pi_E
    ended by STOP where the plan's next step names nothing in view (`sl3.evaluate.agent.next_step_possible`,
    the step asked for as `continue_plan` will ask); `rollout` and the retries as one rollout, within
    `max_steps` actions and `max_fails` refusals counted from `rollout`'s start."""
    desc = plan[-1]
    acts, fails, retries = list(rollout.actions), rollout.failed, 0
    while (len(acts) < max_steps and (max_fails is None or fails < max_fails)
           and agent.retry_due(desc, rollout.stopped, retries, obs, lambda: agent.next_description(d, plan))):
        retries += 1
        rollout, obs = run_executor(agent.executor, env, obs, desc, max_steps - len(acts), on_step=on_step,
                                    max_fails=None if max_fails is None else max_fails - fails,
                                    state=agent.policy.start_executor(desc), grounded=agent.grounded)
        acts += rollout.actions
        fails += rollout.failed
    return Rollout(acts, fails, rollout.stopped, len(acts)), obs


def end_to_end(agent: Agent, env: Any, trajectories: Sequence[Trajectory], goals: Sequence[str],
               max_steps: int = 1000, max_subtask_steps: int = MAX_SUBTASK_STEPS, max_fails: int | None = MAX_FAILS
               ) -> dict[str, Any]:
    """Task success rate from the goal text alone (paper Table 2b): the ladder's learned rung (pi_C plans
    step by step on its own steps; pi_E, or with `agent.use_planner` the planner for navigation steps,
    executes each, sl3.evaluate.ladder), with each failed episode's first failing step and why.

    Episodes whose goal already holds in the initial state are not scored and are counted under
    `skipped_goal_at_start`: ALFRED's tasks are generated so that the expert has something to do, so
    this is our simulator's reconstruction being wrong (e.g. geometric initial containment puts some
    knife on some side table), and any policy would "succeed" there (3 of valid_seen's 251 episodes,
    54 of train's 6,574).
    """
    from sl3.evaluate.ladder import Rung, rung_results

    rung = Rung("pi_C", "planner" if agent.use_planner and not agent.policy.flat else "pi_E", "pi_E")
    return rung_results(rung, agent, env, trajectories, goals, None, max_steps, max_subtask_steps, max_fails,
                        progress="end-to-end")
