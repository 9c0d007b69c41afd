"""The hierarchical agent that acts in the simulator: pi_C writes a plan step, pi_E executes it until STOP.

Works for every registered policy through its interface (`sl3.policies`): the policy names the description
pi_E executes for each step (sl3: pi_C's next step; seq2seq: the goal; seq2seq2seq: pi_C's whole plan);
- (SL)^3+planner: steps starting "Find" / "Go to" are executed by the shortest-path planner with the map
  (paper §4 "Model variants for exploration") instead of pi_E.

The same `Agent` is the public one (`sl3.load`): `plan(goal)` is pi_C's plan, and `reset(goal)` /
`act(observation)` step it through an episode of `gymnasium.make("sl3/ALFRED-v0")` one action at a time,
as the end-to-end evaluation does (`sl3.evaluate.ladder`, its learned row), pointing only at what is in
view (`sl3.sim.grounding`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import torch

from sl3.alfred.language import is_navigation_description
from sl3.errors import UsageError
from sl3.sim.grounding import grounding
from sl3.interface import ActionSpec
from sl3.policies import Policy

MAX_FAILS = 10  # ALFRED's evaluation: an episode ends at its 10th refused action
MAX_PLAN_LEN = 20  # plan steps of one episode, where the domain names no cap of its own (ALFRED's)
MAX_SUBTASK_STEPS = 100  # pi_E's actions for one plan step before the agent moves on
# the agent's navigation retries on ALFRED (`Agent.nav_retries`; 0 is the paper's protocol): on dev, end to end
# 10 -> 15 of 118 at the quick scale (two seeds), 65 -> 105 of 493 at the default scale (two seeds, intervals
# apart), four retries no better than two (docs/experiments/2026-12-21-navigation-retry.md)
NAV_RETRIES = 2


@dataclass
class Rollout:
    actions: list[ActionSpec]
    failed: int  # actions the simulator refused
    stopped: bool  # pi_E chose STOP (not the step limit, not an unparsable action)
    steps: int


def next_step_possible(obs: dict[str, Any], nxt: str | None) -> bool:
    """Whether the plan's next step can start where the agent stands, by its observation: True with no next step,
    a navigation step or one naming no object, else whether an object it names is in view
    (`sl3.sim.grounding.named_in_view`). A navigation step pi_E stopped where this is False is run again
    (`Agent.nav_retries`)."""
    from sl3.alfred.skills import mentioned_objects
    from sl3.sim.grounding import named_in_view

    if not nxt or is_navigation_description(nxt):
        return True
    named = mentioned_objects(nxt)
    return not named or named_in_view(obs, named)


def plan_cap(domain: Any) -> int:
    """The most plan steps the agent writes in one episode of `domain`: the domain's own `max_plan_len` where
    it has one (BabyAI's expert narrates ~30 steps on BossLevel), else MAX_PLAN_LEN."""
    cap = getattr(domain, "max_plan_len", None)
    if cap is None:
        return MAX_PLAN_LEN
    if not isinstance(cap, int) or isinstance(cap, bool) or cap < 1:
        raise ValueError(f"the {getattr(domain, 'name', type(domain).__name__)} domain's max_plan_len must be an "
                         f"integer >= 1, got {cap!r}")
    return cap


def obs_tensors(obs: dict[str, Any]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """An env observation's (K, F) float, (K,) bool and (S,) float tensors (its "mission" is not read)."""
    return (torch.as_tensor(obs["obs_feats"], dtype=torch.float32), torch.as_tensor(obs["obs_mask"], dtype=torch.bool),
            torch.as_tensor(obs["state_feats"], dtype=torch.float32))


def expert_observations(env: Any, trajectory: Any) -> list[dict[str, Any]]:
    """The observation before each expert action of `trajectory` in `env` (reset to its start), up to its
    first action the simulator refuses: what a policy that `forces_prefix` is forced on online."""
    obs, _ = env.reset(options={"trajectory": trajectory})
    out = []
    for a in trajectory.low_actions:
        out.append(obs)
        obs, _, _, _, info = env.step(a)
        if not info["success"]:
            break  # env.reset(expert_steps=n) past this point raises: such subtasks are never scored
    return out


def run_executor(executor: Any, env: Any, obs: dict[str, Any], description: str, max_steps: int,
                 on_step: Callable[[dict[str, Any]], bool] | None = None,
                 max_fails: int | None = None, state: Any = None,
                 grounded: bool = True) -> tuple[Rollout, dict[str, Any]]:
    """Roll pi_E out for one description from the env's current state until STOP, an unparsable action,
    `max_steps`, `max_fails` actions refused by the simulator (ALFRED's evaluation ends an episode at
    its 10th failed action), or `on_step(info)` returning True (e.g. the goal holds). `state`: pi_E's
    rollout state to continue (`Policy.start_executor`, e.g. forced on the expert prefix); default
    `executor.start(description)`. `grounded`: pi_E chooses only among the actions it can point at in the
    current observation (sl3.sim.grounding: objects in view, the held object for a put), as ALFRED's
    agents act through a mask on the frame. Returns the rollout and the last obs."""
    state = executor.start(description) if state is None else state
    acts: list[ActionSpec] = []
    failed = 0
    for _ in range(max_steps):
        if max_fails is not None and failed >= max_fails:
            break
        out, state = executor.step(state, *obs_tensors(obs), **({"allowed": grounding(obs)} if grounded else {}))
        if out.stop or out.action is None:
            return Rollout(acts, failed, out.stop, len(acts)), obs
        obs, _, _, _, info = env.step(out.action)
        acts.append(out.action)
        failed += not info["success"]
        if on_step is not None and on_step(info):
            return Rollout(acts, failed, False, len(acts)), obs
    return Rollout(acts, failed, False, len(acts)), obs


DESCRIPTION_SOURCES = ("controller", "gold")


@dataclass
class Agent:
    """A policy acting in the simulator; with `use_planner`, "Find"/"Go to" steps go to the planner.

    As a Python object (`sl3.load(run)`): `plan(goal)` -> pi_C's steps; `reset(goal)`, then `act(obs)` -> the
    next action for `env.step`, None once the plan has ended; `steps`, `step` and `step_index` say where in
    its plan the agent is."""

    policy: Policy
    use_planner: bool = False
    # pi_E's descriptions in the teacher-forced protocols: "controller" (pi_C on the gold plan prefix, the
    # paper's setting) or "gold" (the human steps), so controller and executor errors separate
    descriptions: str = "controller"
    # pi_E acts only on what it can point at in view (sl3.sim.grounding); False: the raw argmax (ablation)
    grounded: bool = True
    max_subtask_steps: int = MAX_SUBTASK_STEPS  # act(): pi_E's actions per plan step (flat policies: no limit)
    max_plan_len: int = MAX_PLAN_LEN  # act() and closed loop: plan steps of one episode (`plan_cap` of the domain)
    # a navigation step pi_E stopped where the plan's next step names nothing in view is run again, at most this
    # often (re-planning after a failed step, docs/experiments/2026-12-21-navigation-retry.md); 0: never
    nav_retries: int = 0
    # the episode act() is in: its goal, the plan steps written so far, pi_E's rollout state of the last one
    goal: str | None = field(default=None, init=False)
    steps: list[str] = field(default_factory=list, init=False)
    _rollout: Any = field(default=None, init=False, repr=False)
    _step_actions: int | None = field(default=None, init=False, repr=False)  # None: no step under way
    _retries: int = field(default=0, init=False, repr=False)  # times the current step was run again
    _pending: str | None = field(default=None, init=False, repr=False)  # pi_C's next step, asked for early

    def __post_init__(self) -> None:
        if self.descriptions not in DESCRIPTION_SOURCES:
            raise ValueError(f"descriptions must be one of {DESCRIPTION_SOURCES}, got {self.descriptions!r}")
        if not isinstance(self.nav_retries, int) or isinstance(self.nav_retries, bool) or self.nav_retries < 0:
            raise ValueError(f"nav_retries must be an integer >= 0, got {self.nav_retries!r}")
        if not isinstance(self.max_plan_len, int) or isinstance(self.max_plan_len, bool) or self.max_plan_len < 1:
            raise ValueError(f"max_plan_len must be an integer >= 1, got {self.max_plan_len!r}")

    @property
    def controller(self) -> Any:
        return self.policy.controller

    @property
    def executor(self) -> Any:
        return self.policy.executor

    # ------------------------------------------------------------------ the public agent

    @torch.no_grad()
    def plan(self, goal: str, beam_size: int = 1) -> list[str]:
        """pi_C's plan for `goal`: its step descriptions, greedy (beam search with beam_size > 1); (SL)^3 plans a
        goal of several clauses clause by clause (`SL3Policy.compose`)."""
        if self.controller is None:
            raise UsageError(f"the {self.policy.name} policy has no controller (its plan is the goal itself)")
        return self.policy.plans([goal], beam_size=beam_size)[0]

    def reset(self, goal: str) -> None:
        """Start an episode of `goal` (an env observation's "mission"): no plan step written yet."""
        if not isinstance(goal, str) or not goal.strip():
            raise UsageError(f"reset(goal): the goal must be a non-empty text, got {goal!r}")
        self.goal, self.steps, self._rollout, self._step_actions = " ".join(goal.split()), [], None, None
        self._retries, self._pending = 0, None

    @property
    def step(self) -> str | None:
        """The plan step pi_E is executing (or last executed), None before the first act()."""
        return self.steps[-1] if self.steps else None

    @property
    def step_index(self) -> int | None:
        """The index of `step` in `steps`, None before the first act()."""
        return len(self.steps) - 1 if self.steps else None

    @torch.no_grad()
    def act(self, observation: dict[str, Any]) -> ActionSpec | None:
        """The next action for `observation` (an env observation: obs_feats, obs_mask, state_feats, mission),
        or None once the agent's plan has ended. pi_C writes each step on its own previous ones
        (`Policy.next_description`), pi_E acts on it until STOP or `max_subtask_steps`, then pi_C writes the next,
        at most `max_plan_len` steps (the run's domain's cap, `plan_cap`: `sl3.load` sets it): the end-to-end
        protocol's learned agent (sl3.evaluate.ladder, sl3.evaluate.closed_loop). Without a
        `reset`, the episode's goal is the observation's "mission". The refused-action and episode limits are
        the caller's (the env truncates at its max_steps)."""
        if self.use_planner:
            raise UsageError("act(): the planner navigates with the simulator's map, which an observation does not "
                             "carry; use Agent(policy) without use_planner, or sl3.evaluate.online.end_to_end")
        if self.goal is None:
            if not isinstance(observation.get("mission"), str):
                raise UsageError('act(): call reset(goal) first, or pass an observation with its "mission"')
            self.reset(observation["mission"])
        assert self.goal is not None
        while True:
            if self._step_actions is None:  # the last step has ended: pi_C writes the next
                if len(self.steps) >= self.max_plan_len:
                    return None
                desc = self._pending if self._pending is not None else self.policy.next_description(self.goal, self.steps)
                self._pending = None
                if desc is None:
                    return None
                self.steps.append(desc)
                self._rollout, self._step_actions, self._retries = self.executor.start(desc), 0, 0
            if not self.policy.flat and self._step_actions >= self.max_subtask_steps:
                self._step_actions = None
                continue
            out, self._rollout = self.executor.step(self._rollout, *obs_tensors(observation),
                                                    **({"allowed": grounding(observation)} if self.grounded else {}))
            if out.stop and self._retry(observation):
                continue
            if out.stop or out.action is None:
                self._step_actions = None
                continue
            self._step_actions += 1
            return out.action

    def retry_due(self, desc: str, stopped: bool, retries: int, observation: dict[str, Any],
                  next_step: Callable[[], str | None]) -> bool:
        """Whether step `desc`, just ended, is run again from here (re-planning after a failed step, issue 33):
        a hierarchical policy's navigation step that pi_E ended by STOP (`stopped`), run again fewer than
        `nav_retries` times so far (`retries`), where the plan's next step (`next_step()`, asked for only
        then) cannot start in `observation` (`next_step_possible`). Every protocol asks this one question;
        the episode's own limits (actions, refusals) are the caller's."""
        if self.policy.flat or not stopped or retries >= self.nav_retries or not is_navigation_description(desc):
            return False
        return not next_step_possible(observation, next_step())

    def _retry(self, observation: dict[str, Any]) -> bool:
        """After pi_E's STOP: whether the step starts again from here (`retry_due`); pi_C's next step, asked
        for to decide, is kept for when it is due."""
        desc = self.steps[-1]

        def pending() -> str | None:
            self._pending = self.policy.next_description(self.goal or "", self.steps)
            return self._pending

        if not self.retry_due(desc, True, self._retries, observation, pending):
            return False
        self._retries += 1
        self._rollout, self._step_actions = self.executor.start(desc), 0
        return True

    # ------------------------------------------------------------------ the evaluation protocols

    def first_description(self, goal: str, gold_prefix: Sequence[str]) -> str:
        """The description of the next step, the controller teacher-forced on the gold plan prefix."""
        return self.policy.describe(goal, gold_prefix)

    def step_description(self, demo: Any, k: int) -> str:
        """What pi_E executes for subtask k of a demonstration in the teacher-forced protocols."""
        if self.descriptions == "gold":
            return self.policy.gold_description(demo, k)
        return self.first_description(demo.goal, demo.descriptions[:k])

    def next_description(self, demo: Any, plan: Sequence[str]) -> str | None:
        """The step after `plan` when the agent goes on by itself past a teacher-forced step (the online
        protocol's `continue_plan`): pi_C's next step on `plan`, or with `descriptions="gold"` the next human
        step; None when the plan has ended."""
        if self.descriptions == "gold":
            k = len(plan)
            return self.policy.gold_description(demo, k) if k < len(demo.descriptions) else None
        return self.policy.next_description(demo.goal, plan)

    def is_planner_step(self, description: str) -> bool:
        # a flat policy's one step is the whole task: there is no navigation step to hand over
        return self.use_planner and not self.policy.flat and is_navigation_description(description)
