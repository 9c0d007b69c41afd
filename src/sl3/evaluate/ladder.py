"""The evaluation ladder: end-to-end task success with each component of the agent replaced in
turn by its oracle, so each component's share of the failures is a number, and every failed episode says
where and why it failed first.

A rung is (controller, navigation, interactions):
- controller: "gold" (the demonstration's own plan, navigation steps abstracted) or "pi_C" (free running);
- navigation (the "Go to"/"Find" steps): "expert" (the shortest path to the pose the expert's own
  navigation segment ended at), "planner" (paper §4: ground-truth map and object positions, aimed at the
  plan's next step, sl3.evaluate.planner_steps) or "pi_E";
- interactions (every other step): "expert" (the expert's class-level actions of the matched segment,
  re-resolved to instances the simulator sees, sl3.evaluate.gold_rollout) or "pi_E".

Which gold subgoal a pi_C step is: the next unmatched one when the step asks for it at skill level
(`sl3.alfred.skills.step_matches`). The oracles act only on matched steps; rows without "gold" or
"expert" read nothing of the episode's plan, route or actions to act (the gold subgoals are read only to
say, after each step, whether it reached its subgoal: the failure diagnosis).

Failure reasons (the first failing step of a failed episode):
  controller: wrong skill/object | controller: ended the plan early | controller: plan too long |
  navigation: did not reach | interaction: refused | interaction: wrong STOP | interaction: step limit |
  episode: refused-action limit | episode: step limit | goal not met after the plan (and, for a flat policy,
  whose one step is the whole task, executor: stopped before the goal).
"""

from __future__ import annotations

import statistics
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Sequence

from sl3.alfred.language import is_navigation_description
from sl3.alfred.records import Trajectory
from sl3.evaluate.agent import MAX_FAILS, MAX_PLAN_LEN, MAX_SUBTASK_STEPS, Agent, run_executor
from sl3.evaluate.metrics import EpisodeScore, Rate, alfred_metrics
from sl3.logs import progress as progress_bar

CONTROLLERS = ("gold", "pi_C")
NAVIGATORS = ("expert", "planner", "pi_E")
INTERACTORS = ("expert", "pi_E")


@dataclass(frozen=True)
class Rung:
    controller: str = "pi_C"
    navigation: str = "pi_E"
    interactions: str = "pi_E"

    def __post_init__(self) -> None:
        for value, allowed in ((self.controller, CONTROLLERS), (self.navigation, NAVIGATORS),
                               (self.interactions, INTERACTORS)):
            if value not in allowed:
                raise ValueError(f"{value!r} is not one of {allowed}")

    @property
    def name(self) -> str:
        return f"{self.controller} plan / {self.navigation} navigation / {self.interactions} interactions"

    @property
    def learned_only(self) -> bool:
        """No oracle in the row: what the paper's end-to-end figure measures."""
        return (self.controller, self.interactions) == ("pi_C", "pi_E") and self.navigation != "expert"


def all_rungs() -> list[Rung]:
    """The 12 rows, from all oracles to all learned."""
    return [Rung(c, n, i) for c in CONTROLLERS for n in NAVIGATORS for i in INTERACTORS]


@dataclass
class Episode:
    task_id: str
    task_type: str
    success: bool
    steps: int = 0  # the agent's path length: every action it took, refused ones included
    failed_actions: int = 0
    goal_conditions: tuple[int, int] = (0, 0)  # (met, total) at the end, ALFRED's counting
    expert_steps: int = 0  # the expert's path length: the trajectory's low-level actions
    plan: list[str] = field(default_factory=list)
    failure: dict[str, Any] | None = None  # {"step", "description", "reason", "detail"} of the first failing step


class _Run:
    """One episode of one rung (state shared by its steps)."""

    def __init__(self, rung: Rung, agent: Agent, env: Any, traj: Trajectory, goal: str,
                 gold_plan: Sequence[str] | None, max_steps: int, max_subtask_steps: int,
                 max_fails: int | None, poses: dict[str, list[Any]] | None = None) -> None:
        self.rung, self.agent, self.env, self.traj, self.goal = rung, agent, env, traj, goal
        self.gold_plan = tuple(gold_plan or ())
        self.max_steps, self.max_subtask_steps, self.max_fails = max_steps, max_subtask_steps, max_fails
        self.subgoals = list(traj.subgoals)
        self.ep = Episode(traj.task_id, traj.task_type, False)
        self.cursor = 0  # gold subgoals matched so far
        self.pending: str | None = None
        # the expert's segment poses by task id, shared by the rungs of one ladder (one replay per episode)
        self.poses = {} if poses is None else poses
        # (step, description, how pi_E's navigation ended or None) of a navigation step not judged yet
        self.nav_miss: tuple[int, str, dict[str, Any] | None] | None = None

    # ------------------------------------------------------------------------------------------ steps
    def fail(self, reason: str, detail: str = "", step: int | None = None) -> None:
        if self.ep.failure is None:
            i = len(self.ep.plan) - 1 if step is None else step
            self.ep.failure = {"step": i, "description": self.ep.plan[i] if i >= 0 else None,
                               "reason": reason, "detail": detail}

    def judge_navigation(self) -> None:
        if self.nav_miss is not None:
            step, desc, how = self.nav_miss
            self.fail("navigation: did not reach", desc, step)
            if how is not None and self.ep.failure is not None and self.ep.failure["step"] == step:
                self.ep.failure["navigation"] = how
            self.nav_miss = None

    def next_step(self) -> str | None:
        """The plan's next step, consumed (`peek_next` says it without)."""
        desc = self.peek_next()
        self.pending = None
        return desc

    def peek_next(self) -> str | None:
        """The plan's next step before it is due: the gold one, or pi_C's asked for once and kept (`pending`;
        greedy, so asking after acting would give the same step)."""
        if self.rung.controller == "gold":
            k = len(self.ep.plan)
            return self.gold_plan[k] if k < len(self.gold_plan) else None
        if self.pending is None:
            self.pending = self.agent.policy.next_description(self.goal, self.ep.plan)
        return self.pending

    def match(self, desc: str, navigation: bool) -> int | None:
        """The gold subgoal this step is (for the diagnosis and the oracles), or None.

        A navigation step is the gold navigation subgoal due next whatever place it names: the first
        place is where the object happens to be, which the goal text cannot tell, and what counts is
        whether the next interaction can be done where it ends (`navigate`). An interaction step is the
        next gold interaction when it asks for it at skill level (a gold navigation step pi_C left out
        is skipped)."""
        from sl3.alfred.skills import step_matches

        k, sgs = self.cursor, self.subgoals
        if self.rung.controller == "gold":
            self.cursor = k + 1
            return k if k < len(sgs) else None
        if navigation:
            if k < len(sgs) and sgs[k].action == "GotoLocation":
                self.cursor = k + 1
                return k
            return None  # an extra navigation step: no gold counterpart, and no failure by itself
        if k < len(sgs) and sgs[k].action == "GotoLocation":
            k += 1
        if k < len(sgs) and step_matches(desc, sgs[k].action, sgs[k].args):
            self.cursor = k + 1
            return k
        return None

    def limits_hit(self) -> bool:
        return self.env.steps >= self.max_steps or (self.max_fails is not None and self.ep.failed_actions >= self.max_fails)

    def act(self, action: Any) -> dict[str, Any]:
        _, _, _, _, info = self.env.step(action)
        self.ep.failed_actions += not info["success"]
        return info

    def navigate(self, desc: str, j: int | None) -> None:
        """One navigation step by the rung's navigator. Where it misses subgoal j, pi_E's miss also says how
        its rollout ended (STOP, the step's budget, the refused-action limit), whether it had the target in
        view on the way (`passed_target`: it saw what it was sent to and went on or turned away) and how many
        actions the expert's own end pose still was (`to_expert_pose`)."""
        from sl3.evaluate.planner_steps import planner_goto

        how: dict[str, Any] | None = None
        if self.rung.navigation == "expert":
            if j is None:
                return
            for a in self._expert_path(j) or []:
                self.act(a)
                if self.limits_hit():
                    break
        elif self.rung.navigation == "planner":
            # the planner goes where the plan's next step can be done, so that step is asked for first
            nxt = self.peek_next()
            self.ep.failed_actions += planner_goto(self.env, desc, nxt, self.ep.plan[:-1])[1]
        else:
            seen = {"target": False, "actions": 0}

            def watch(j: int | None = j) -> None:
                seen["actions"] += 1
                if j is not None:
                    seen["target"] = seen["target"] or reached(self.env.world, self.subgoals, j)

            stopped, _ = self._executor(desc, watch)
            # re-planning after a failed step (issue 33): pi_E stopped where the plan's next step cannot be
            # done (none of the objects it names in view), so the step is tried again from here, a fresh rollout
            retries = 0
            while not self.limits_hit() and self.agent.retry_due(desc, stopped, retries, self.env._obs(), self.peek_next):
                retries += 1
                stopped, _ = self._executor(desc, watch)
            out_of_fails = self.max_fails is not None and self.ep.failed_actions >= self.max_fails
            how = {"ended": "STOP" if stopped else "refused-action limit" if out_of_fails else "step limit",
                   "actions": seen["actions"], "passed_target": seen["target"]}
        if j is not None and not reached(self.env.world, self.subgoals, j):
            # judged at the next step: when that step is the controller's mistake (it names another
            # object), the planner went where it was told and the controller is the one to blame
            if how is not None:
                from sl3.sim.tasks import subgoal_classes

                how["to_expert_pose"] = self._distance_to_expert_pose(j)
                # the place the gold step goes to (a counter top, say) in view: stopped at the wrong one of it
                how["place_in_view"] = class_in_view(self.env.world, subgoal_classes(self.subgoals[j])[0])
            self.nav_miss = (len(self.ep.plan) - 1, desc, how)

    def interact(self, desc: str, j: int | None) -> None:
        from sl3.sim.tasks import subgoal_satisfied

        refused: list[str] = []
        stopped = True
        if self.rung.interactions == "expert":
            if j is None:
                return
            from sl3.evaluate.gold_rollout import expert_act, step_target

            target = step_target(self.subgoals, j)
            for a in self.traj.low_actions:
                if a.high_idx != j:
                    continue
                info = self.act(expert_act(self.env.world, a, target))
                if not info["success"]:
                    refused.append(f"{info['action']}: {info['reason']}")
                if self.limits_hit():
                    break
        else:
            stopped, refused = self._executor(desc)
        if j is None or subgoal_satisfied(self.env.world, self.subgoals[j]):
            return
        if refused:
            self.fail("interaction: refused", refused[0])
        elif stopped:
            self.fail("interaction: wrong STOP", desc)
        else:
            self.fail("interaction: step limit", desc)

    def _executor(self, desc: str, watch: Callable[[], None] | None = None) -> tuple[bool, list[str]]:
        """pi_E on `desc` until its STOP, the step's budget or the episode's limits; `watch()` after every
        action. Returns (whether pi_E chose STOP, the refused actions)."""
        refused: list[str] = []

        def on_step(info: dict[str, Any]) -> bool:
            if not info["success"]:
                refused.append(f"{info['action']}: {info['reason']}")
            if watch is not None:
                watch()
            return bool(info["goal_satisfied"])

        budget = min(self.max_steps if self.agent.policy.flat else self.max_subtask_steps,
                     self.max_steps - self.env.steps)
        fails_left = None if self.max_fails is None else self.max_fails - self.ep.failed_actions
        roll, _ = run_executor(self.agent.executor, self.env, self.env._obs(), desc, budget, on_step=on_step,
                               max_fails=fails_left, grounded=self.agent.grounded)
        self.ep.failed_actions += roll.failed
        return roll.stopped, refused

    def _distance_to_expert_pose(self, j: int) -> int | None:
        """Navigation actions from where the agent stands to the pose the expert's segment j ended at
        (None where the map has no path)."""
        path = self._expert_path(j)
        return None if path is None else len(path)

    def _expert_path(self, j: int) -> list[str] | None:
        """Navigation actions to the pose the expert's segment j ended at (shortest path on the map)."""
        from sl3.sim.planner import bfs, successors

        assert self.traj.task_id in self.poses, "computed before the episode starts (run)"
        world = self.env.world
        want = self.poses[self.traj.task_id][j]
        nav = world.scene.navigable
        return bfs(world.pose, lambda p: successors(p, nav), lambda p: p == want)  # type: ignore[arg-type]

    # ---------------------------------------------------------------------------------------- episode
    def run(self) -> Episode | None:
        from sl3.sim.tasks import goal_conditions, goal_satisfied

        _, info = self.env.reset(options={"trajectory": self.traj})
        if info["goal_satisfied"]:
            return None
        if self.rung.navigation in ("expert", "pi_E"):  # pi_E's: only to say how far a miss ended from it
            if self.traj.task_id not in self.poses:
                self.poses[self.traj.task_id] = expert_segment_poses(self.env, self.traj)
                self.env.reset(options={"trajectory": self.traj})
        done = False
        for _ in range(MAX_PLAN_LEN):
            desc = self.next_step()
            if desc is None:
                break
            self.ep.plan.append(desc)
            if self.agent.policy.flat:  # one step, the whole task: nothing to match or hand to a planner
                self.interact(desc, None)
            else:
                nav = is_navigation_description(desc)
                j = self.match(desc, nav)
                if j is None and not nav and self.cursor < len(self.subgoals):
                    k = self.cursor
                    if self.subgoals[k].action == "GotoLocation" and k + 1 < len(self.subgoals):
                        k += 1
                    due = self.subgoals[k]
                    self.fail("controller: wrong skill/object", f"the gold step due: {due.action} {' '.join(due.args)}")
                self.judge_navigation()
                (self.navigate if nav else self.interact)(desc, j)
            done = goal_satisfied(self.env.world)
            if done or self.limits_hit():
                break
        else:
            if not done:
                self.fail("controller: plan too long")
        self.judge_navigation()
        self.ep.success = done
        self.ep.steps = self.env.steps
        self.ep.goal_conditions = goal_conditions(self.env.world)
        self.ep.expert_steps = len(self.traj.low_actions)
        if done:
            self.ep.failure = None  # a step that went wrong and was made good is no failure of the episode
        else:
            if self.max_fails is not None and self.ep.failed_actions >= self.max_fails:
                self.fail("episode: refused-action limit")
            elif self.env.steps >= self.max_steps:
                self.fail("episode: step limit")
            elif self.agent.policy.flat:
                self.fail("executor: stopped before the goal")
            elif self.cursor < len(self.subgoals):
                self.fail("controller: ended the plan early")
            else:
                self.fail("goal not met after the plan")
        return self.ep


def reached(world: Any, subgoals: Sequence[Any], j: int) -> bool:
    """Whether navigation subgoal j ended where the next subgoal can act: an instance of the class it acts
    on is visible (its receptacle's where the object is held, as for a put; a closed container holding
    one stands in for it). Class level, unlike ALFRED's GoTo test, which also asks for the expert's pose."""
    from sl3.sim.tasks import subgoal_classes, subgoal_satisfied

    if j + 1 >= len(subgoals):
        return subgoal_satisfied(world, subgoals[j])
    obj, rec = subgoal_classes(subgoals[j + 1])
    held = world.held_object()
    return class_in_view(world, rec if held is not None and held.cls == obj and rec else obj)


def class_in_view(world: Any, cls: str) -> bool:
    """Whether an instance of `cls` is visible, a closed container holding one standing in for it."""
    view = world.view()
    for o in world.objects:
        if o.removed or o.cls != cls:
            continue
        while world.hidden(o) and o.parent is not None:
            o = world.objects[o.parent]
        if view.visible[o.idx]:
            return True
    return False


def expert_segment_poses(env: Any, traj: Trajectory) -> list[Any]:
    """The agent's pose after each gold segment of the expert's own replay (env reset to the start)."""
    env.reset(options={"trajectory": traj})
    poses = [env.world.pose] * traj.num_subgoals
    for a in traj.low_actions:
        env.step(a)
        poses[a.high_idx] = env.world.pose
    return poses


def run_episode(rung: Rung, agent: Agent, env: Any, traj: Trajectory, goal: str,
                gold_plan: Sequence[str] | None = None, max_steps: int = 1000, max_subtask_steps: int = MAX_SUBTASK_STEPS,
                max_fails: int | None = MAX_FAILS, poses: dict[str, list[Any]] | None = None) -> Episode | None:
    """One episode of `rung` from the initial state; None when the goal already holds there (not scored).
    ``poses``: the expert's segment poses by task id, filled and reused (`expert_segment_poses`)."""
    if rung.controller == "gold" and gold_plan is None:
        raise ValueError("a gold-plan rung needs the demonstration's plan")
    return _Run(rung, agent, env, traj, goal, gold_plan, max_steps, max_subtask_steps, max_fails, poses).run()


def rung_results(rung: Rung, agent: Agent, env: Any, trajectories: Sequence[Trajectory], goals: Sequence[str],
                 gold_plans: Sequence[Sequence[str]] | None = None, max_steps: int = 1000,
                 max_subtask_steps: int = MAX_SUBTASK_STEPS, max_fails: int | None = MAX_FAILS,
                 progress: str | None = None, poses: dict[str, list[Any]] | None = None) -> dict[str, Any]:
    """Success rate (with by_task_type), ALFRED's SR, GC, PLW-SR and PLW-GC (`alfred`, overall and by task
    type: sl3.evaluate.metrics.alfred_metrics), the count of each first-failure reason, and every episode.
    ``poses``: `run_episode`'s, shared across the rungs of a ladder."""
    rate, by_type, reasons, episodes, skipped = Rate(), {}, {}, [], 0
    scores: list[tuple[str, EpisodeScore]] = []
    items = list(zip(trajectories, goals, gold_plans or [None] * len(trajectories)))
    for traj, goal, plan in progress_bar(items, desc=progress or rung.name, unit="episode", disable=progress == ""):
        ep = run_episode(rung, agent, env, traj, goal, plan, max_steps, max_subtask_steps, max_fails, poses)
        if ep is None:
            skipped += 1
            continue
        rate.add(ep.success)
        by_type.setdefault(traj.task_type, Rate()).add(ep.success)
        if ep.failure is not None:
            reasons[ep.failure["reason"]] = reasons.get(ep.failure["reason"], 0) + 1
        scores.append((traj.task_type, episode_score(ep)))
        episodes.append(asdict(ep))
    alfred = alfred_metrics([s for _, s in scores])
    alfred["by_task_type"] = {k: alfred_metrics([s for t, s in scores if t == k]) for k in sorted(by_type)}
    out = {"success_rate": rate.to_json(), "alfred": alfred, "skipped_goal_at_start": skipped, "max_steps": max_steps,
           "max_fails": max_fails, "by_task_type": {k: v.to_json() for k, v in sorted(by_type.items())},
           "failure_reasons": dict(sorted(reasons.items(), key=lambda kv: -kv[1])), "episodes": episodes}
    if rung.navigation == "pi_E":
        out["navigation_misses"] = navigation_misses(episodes)
    return out


def navigation_misses(episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """How pi_E's navigation ended in the episodes whose first failure is "navigation: did not reach": `n`,
    the count per ending (`ended`: STOP, step limit, refused-action limit), per ending those that had the
    target in view on the way (`passed_target`), those that ended with the gold step's place in view
    (`place_in_view`: at a counter top, but not the one the next step needs), the median of pi_E's actions
    and of the actions still to the expert's pose."""
    hows = [e["failure"]["navigation"] for e in episodes
            if e.get("failure") and e["failure"].get("navigation") is not None]
    ended: dict[str, int] = {}
    passed: dict[str, int] = {}
    for h in hows:
        ended[h["ended"]] = ended.get(h["ended"], 0) + 1
        passed[h["ended"]] = passed.get(h["ended"], 0) + bool(h["passed_target"])

    def median(key: str) -> float | None:
        values = [h[key] for h in hows if h.get(key) is not None]
        return statistics.median(values) if values else None

    return {"n": len(hows), "ended": dict(sorted(ended.items(), key=lambda kv: -kv[1])), "passed_target": passed,
            "place_in_view": sum(bool(h.get("place_in_view")) for h in hows), "actions_median": median("actions"),
            "to_expert_pose_median": median("to_expert_pose")}


def episode_score(ep: Episode | dict[str, Any]) -> EpisodeScore:
    """The record ALFRED's metrics read of an episode (an `Episode` or its JSON form)."""
    e = asdict(ep) if isinstance(ep, Episode) else ep
    met, total = e["goal_conditions"]
    return EpisodeScore(bool(e["success"]), int(met), int(total), int(e["steps"]), int(e["expert_steps"]))


def ladder(agent: Agent, env: Any, demos: Sequence[Any], rungs: Sequence[Rung] | None = None,
           max_steps: int = 1000, max_subtask_steps: int = MAX_SUBTASK_STEPS, max_fails: int | None = MAX_FAILS) -> dict[str, Any]:
    """Every rung on the same episodes (`demos`: one per trajectory): {"rows": [...]}, each row its
    controller / navigation / interactions, success rate and failure reasons (episodes under "episodes")."""
    if agent.policy.flat:
        return {"note": f"the ladder needs a hierarchical policy; {agent.policy.name} is flat"}
    rows = []
    poses: dict[str, list[Any]] = {}  # the expert's replay is the same for every rung: once per episode
    for rung in rungs or all_rungs():
        res = rung_results(rung, agent, env, [d.trajectory for d in demos], [d.goal for d in demos],
                           [d.descriptions for d in demos], max_steps, max_subtask_steps, max_fails, poses=poses)
        rows.append({"controller": rung.controller, "navigation": rung.navigation,
                     "interactions": rung.interactions, "learned_only": rung.learned_only, **res})
    return {"rows": rows}
