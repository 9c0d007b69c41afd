"""Closed-loop evaluation of a trained run in a domain's own environment, for domains other than ALFRED.

The environment decides success, not a copy of its rules: an episode succeeds where the domain's
`goal_satisfied(env)` holds when the agent ends (BabyAI: Minigrid's reward > 0). Three figures, each a rate
with its n and 95% interval (`sl3.evaluate.metrics.Rate`):

- ``end_to_end``: from the goal text alone, pi_C writes the next step on its own previous ones, pi_E acts on
  it until STOP, repeat, until pi_C ends its plan, the env ends the episode (success, or its step limit) or
  the agent's ``max_plan_len`` steps (the domain's cap, `sl3.evaluate.agent.plan_cap`); a flat policy
  (seq2seq, seq2seq2seq) acts on its one description until STOP. The same loop for every policy, on the same
  fresh episodes (paper Table 2b's protocol). An episode's record keeps the plan: pi_C's steps (seq2seq2seq's
  whole plan, which its pi_E reads as one text; seq2seq's one step, the goal);
- ``online``: per gold step type, pi_E (on pi_C's step teacher-forced on the gold plan prefix) from the state
  the expert reached at the step's start, scored by the domain's `subtask_satisfied` after every action, the
  agent going on with its own plan after STOP as in `sl3.evaluate.online` (paper Table 2a); steps the domain
  has no test for (a search) are counted apart;
- ``segmentation``: the alignment DP under the trained pi_E against the domain's gold segments of the
  evaluation demonstrations (`sl3.segmentation.metrics`).

What this needs of an `sl3.interface.OnlineDomain` beyond the protocol: ``eval_demonstrations(n)`` (n
demonstrations of fresh episodes, disjoint from training), ``reset_options(demo, expert_steps)`` (the env's
reset options for a demonstration's episode after its first actions) and optionally ``step_kind(demo, k)``
(per-step-type figures) and ``task_type(demo)`` (end-to-end success by kind of task).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from sl3.errors import UsageError
from sl3.evaluate.agent import Agent, plan_cap, run_executor
from sl3.evaluate.config import EvalConfig
from sl3.evaluate.metrics import Rate
from sl3.interface import Demonstration
from sl3.logs import progress, summary
from sl3.policies import Policy
from sl3.train.config import TrainConfig

log = logging.getLogger(__name__)

DEFAULT_EPISODES = 100
SECTIONS = ("end_to_end", "online", "segmentation")
EVAL_SPLIT = "eval (fresh episodes, disjoint from training)"  # what a result names as its split


class _Tracked:
    """An env that remembers whether its episode has ended (terminated or truncated) and says so in each
    step's info ("done"), so that a rollout stops where the env ends it."""

    def __init__(self, env: Any) -> None:
        self.env, self.done = env, False

    def reset(self, **kw: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        self.done = False
        return self.env.reset(**kw)

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        obs, r, term, trunc, info = self.env.step(action)
        self.done = self.done or bool(term) or bool(trunc)
        return obs, r, term, trunc, {"success": True, **info, "done": self.done}


def rollout_episode(agent: Agent, env: Any, obs: dict[str, Any], max_subtask_steps: int) -> tuple[list[str], int]:
    """One episode from the goal in `obs["mission"]`: pi_C's next step, pi_E until STOP, repeat, at most
    `agent.max_plan_len` steps (module docstring). `env` is a `_Tracked` env just reset to `obs`. Returns the
    plan (pi_C's steps; a flat policy's one step, or seq2seq2seq's pi_C plan that its one step joins) and the
    actions taken."""
    goal = " ".join(str(obs["mission"]).split())
    plan: list[str] = []
    actions = 0
    policy = agent.policy
    while not env.done and len(plan) < agent.max_plan_len:
        desc = policy.next_description(goal, plan)
        if desc is None:
            break
        plan.append(desc)
        limit = 10 ** 6 if policy.flat else max_subtask_steps  # a flat step is the whole task: the env's limit
        rollout, obs = run_executor(agent.executor, env, obs, desc, limit, on_step=lambda info: info["done"],
                                    state=policy.start_executor(desc), grounded=False)
        actions += rollout.steps
        if policy.flat:
            if policy.has_controller:  # seq2seq2seq: its one step is pi_C's whole plan, greedy as first_step's
                plan = agent.plan(goal)
            break
    return plan, actions


def end_to_end(agent: Agent, domain: Any, demos: Sequence[Demonstration], max_subtask_steps: int) -> dict[str, Any]:
    """Success rate of whole episodes from the goal alone, decided by the env (`domain.goal_satisfied`)."""
    env = _Tracked(domain.make_env())
    rate = Rate()
    by_type: dict[str, Rate] = {}
    episodes = []
    for d in progress(demos, desc="end to end (closed loop)", unit="episode"):
        obs, _ = env.reset(options=domain.reset_options(d, 0))
        plan, n_actions = rollout_episode(agent, env, obs, max_subtask_steps)
        ok = bool(domain.goal_satisfied(env.env))
        rate.add(ok)
        by_type.setdefault(domain.task_type(d) if hasattr(domain, "task_type") else "all", Rate()).add(ok)
        episodes.append({"episode": d.episode_id, "goal": d.goal, "success": ok, "actions": n_actions,
                         "expert_actions": len(d.actions), "plan": plan})
    return {"success_rate": rate.to_json(), "by_task_type": {k: r.to_json() for k, r in sorted(by_type.items())},
            "mean_actions": _mean([e["actions"] for e in episodes]),
            "mean_plan_len": _mean([len(e["plan"]) for e in episodes]), "episodes": episodes}


def online_steps(agent: Agent, domain: Any, demos: Sequence[Demonstration], store: Any,
                 max_subtask_steps: int) -> dict[str, Any]:
    """Per-step-type success from the expert's state at each gold step's start (module docstring)."""
    from sl3.evaluate.online import continue_plan

    env = _Tracked(domain.make_env())
    by_kind: dict[str, Rate] = {}
    pooled, unmeasured = Rate(), 0
    policy = agent.policy
    for d in progress(demos, desc="online steps (closed loop)", unit="demo"):
        cuts = [0, *d.gold_boundaries]
        for k in range(d.num_segments):
            kind = domain.step_kind(d, k) if hasattr(domain, "step_kind") else "step"
            obs, _ = env.reset(options=domain.reset_options(d, cuts[k]))
            try:
                domain.subtask_satisfied(env.env, d, k)
            except ValueError:  # a step the domain cannot test in the world (a search)
                unmeasured += 1
                continue
            desc = agent.step_description(d, k)
            reached = {"ok": False}

            def check(info: dict[str, Any], d=d, k=k, reached=reached) -> bool:  # noqa: ANN001
                reached["ok"] = reached["ok"] or bool(domain.subtask_satisfied(env.env, d, k))
                return reached["ok"] or info["done"]

            prefix: tuple[Any, ...] = (None, ())
            if policy.forces_prefix and cuts[k]:
                prefix = (store.demo(d.episode_id).select(torch.arange(cuts[k])), d.actions[:cuts[k]])
            state = policy.start_executor(desc, *prefix)
            first, obs = run_executor(agent.executor, env, obs, desc, max_subtask_steps, on_step=check,
                                      state=state, grounded=False)
            if not reached["ok"] and not env.done:
                continue_plan(agent, env, obs, d, [*d.descriptions[:k], desc], first, max_subtask_steps, None, check)
            by_kind.setdefault(kind, Rate()).add(reached["ok"])
            pooled.add(reached["ok"])
    return {"pooled": pooled.to_json(), "by_step_type": {k: r.to_json() for k, r in sorted(by_kind.items())},
            "unmeasured_steps": unmeasured, "max_steps": max_subtask_steps}


def evaluate_online_domain(run_dir: Path, c: EvalConfig, policy: Policy, cfg: TrainConfig) -> dict[str, Any]:
    """`sl3 evaluate --run RUN` for a run of a domain other than ALFRED (its trained `policy` and config):
    the sections of `c` this module computes (SECTIONS; the others are ALFRED's and say so), on `c.limit`
    fresh episodes (default DEFAULT_EPISODES)."""
    from sl3.evaluate.offline import dp_segmentation
    from sl3.interface.registry import make as make_domain

    domain = make_domain(cfg.data.domain, **cfg.data.domain_settings(cfg.data.evaluation_data(c.data)))
    agent = Agent(policy, descriptions=c.descriptions, grounded=False, max_plan_len=plan_cap(domain))
    if not hasattr(domain, "make_env"):  # demonstrations only (a user's file): what can be measured offline
        return evaluate_offline_domain(run_dir, c, agent, cfg, domain)
    for need in ("make_env", "goal_satisfied", "eval_demonstrations", "reset_options"):
        if not hasattr(domain, need):
            raise UsageError(f"the {domain.name} domain cannot be evaluated closed loop: it has no {need}")
    n = c.limit or DEFAULT_EPISODES
    demos = domain.eval_demonstrations(n)
    store = domain.observations(demos, run_dir / "unused")
    out: dict[str, Any] = {"run": str(run_dir), "policy": cfg.algorithm.policy, "domain": domain.name,
                           "settings": domain.settings(), "split": EVAL_SPLIT,
                           "episodes": len(demos), "trajectories": len(demos), "demonstrations": len(demos),
                           "descriptions": c.descriptions}
    timing: dict[str, float] = {}

    def timed(name: str, fn: Any) -> None:
        t0 = time.time()
        out[name] = fn()
        timing[name] = round(time.time() - t0, 1)
        summary(log, f"{name} ({domain.name}): {_headline(out[name])} ({timing[name]:.1f} s)")

    with torch.no_grad():
        if "end_to_end" in c.sections:
            timed("end_to_end", lambda: end_to_end(agent, domain, demos, c.max_subtask_steps))
        if "online" in c.sections:
            if policy.flat:
                out["online"] = {"note": f"{cfg.algorithm.policy} has no steps: its one step is the whole task"}
            else:
                timed("online", lambda: online_steps(agent, domain, demos, store, c.max_subtask_steps))
        if "segmentation" in c.sections:
            if policy.segments:
                timed("segmentation", lambda: dp_segmentation(agent.executor, demos, store, cfg.model.max_segment_len))
            else:
                out["segmentation"] = {"note": f"{cfg.algorithm.policy} does not segment"}
    for s in c.sections:
        if s not in SECTIONS:
            out[s] = {"note": f"{s} is ALFRED's protocol; the {domain.name} domain is evaluated closed loop"}
    out["wall_s"] = timing
    return out


def _headline(section: dict[str, Any]) -> str:
    for key in ("success_rate", "pooled"):
        if key in section:
            r = section[key]
            return f"{r['rate']} (n={r['n']}, 95% CI {r['ci95']})"
    if "accuracy" in section:
        return f"accuracy {section['accuracy']}"
    return str(section.get("note", ""))


def _mean(xs: Sequence[float]) -> float | None:
    return round(sum(xs) / len(xs), 2) if xs else None


__all__ = ["EVAL_SPLIT", "SECTIONS", "end_to_end", "evaluate_online_domain", "online_steps", "rollout_episode"]


def offline_cache_path(domain: Any, split: str, demos: Sequence[Demonstration]) -> Path:
    """Where an evaluation keeps the observations of these demonstrations (sl3's cache directory, keyed by the
    domain's settings and the episodes; the domain rebuilds a cache that its data no longer matches)."""
    import hashlib
    import json

    from sl3.io import cache_dir

    key = json.dumps(domain.settings(), sort_keys=True, default=str) + "".join(sorted({d.episode_id for d in demos}))
    return cache_dir() / f"obs-{domain.name}-{split}-{hashlib.sha256(key.encode()).hexdigest()[:12]}.npz"


def evaluate_offline_domain(run_dir: Path, c: EvalConfig, agent: Agent, cfg: TrainConfig, domain: Any
                            ) -> dict[str, Any]:
    """`sl3 evaluate --run RUN --split SPLIT` for a domain without an environment (a demonstrations file): the
    DP segmentation of the split's demonstrations that have descriptions and gold segments, against the gold
    (the closed-loop sections need an environment and say so)."""
    from sl3.evaluate.offline import dp_segmentation

    demos = [d for d in domain.demonstrations(c.split) if d.descriptions and d.gold_segments]
    if c.limit:
        demos = demos[: c.limit]
    out: dict[str, Any] = {"run": str(run_dir), "policy": cfg.algorithm.policy, "domain": domain.name,
                           "settings": domain.settings(), "split": c.split, "demonstrations": len(demos)}
    for s in c.sections:
        if s != "segmentation":
            out[s] = {"note": f"{s} needs an environment; the {domain.name} domain has demonstrations only"}
    if "segmentation" in c.sections:
        if not agent.policy.segments:
            out["segmentation"] = {"note": f"{cfg.algorithm.policy} does not segment"}
        elif not demos:
            out["segmentation"] = {"note": f"no demonstration of {c.split} has both descriptions and gold segments"}
        else:
            store = domain.observations(demos, offline_cache_path(domain, c.split, demos))
            t0 = time.time()
            with torch.no_grad():
                out["segmentation"] = dp_segmentation(agent.executor, demos, store, cfg.model.max_segment_len)
            summary(log, f"segmentation ({domain.name}, {c.split}): {_headline(out['segmentation'])} "
                         f"({time.time() - t0:.1f} s)")
    return out
