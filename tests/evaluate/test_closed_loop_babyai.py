"""The seq2seq2seq baseline closed loop in Minigrid through the same commands as (SL)^3 (`sl3 train --domain
babyai --policy seq2seq2seq`, `sl3 evaluate --json`), and the agent's plan cap as its domain's: BabyAI's
plans are not cut at ALFRED's 20 steps, in `sl3.load(run).act` nor in the closed loop."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import torch

from sl3.cli import main
from sl3.domains.babyai import BabyAIDomain
from sl3.evaluate.agent import MAX_PLAN_LEN, Agent, plan_cap
from sl3.evaluate.closed_loop import _Tracked, rollout_episode
from sl3.interface import ActionSpec
from sl3.policies.sl3 import SL3Policy


@pytest.fixture(scope="module")
def s2s2s_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("babyai-s2s2s")
    run, cache = root / "run", root / "cache"
    torch.set_num_threads(1)
    rc = main(["train", "--domain", "babyai", "--level", "GoToLocal", "--demos", "40", "--preset", "micro",
               "--policy", "seq2seq2seq", "--fraction", "1.0", "--epochs", "1", "--out", str(run),
               "--data", str(cache)])
    assert rc == 0
    return run, cache


def test_seq2seq2seq_is_evaluated_closed_loop_with_its_plan(s2s2s_run: tuple[Path, Path], tmp_path: Path) -> None:
    import sl3
    from sl3.policies.baselines import join_plan

    run, cache = s2s2s_run
    out = tmp_path / "eval.json"
    assert main(["evaluate", "--run", str(run), "--data", str(cache), "--limit", "4", "--json", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["policy"] == "seq2seq2seq"
    e2e = res["end_to_end"]
    eps = e2e["episodes"]
    assert e2e["success_rate"]["n"] == 4 == len(eps)
    assert e2e["success_rate"]["rate"] == sum(e["success"] for e in eps) / 4
    # flat: no per-step figures and no segmentation, each said so
    assert "note" in res["online"] and "note" in res["segmentation"]
    # each episode's plan is pi_C's greedy plan for its goal, the one pi_E read joined into one text
    agent = sl3.load(run, data=cache)
    assert agent.policy.flat and agent.policy.has_controller
    for e in eps:
        assert e["plan"] == agent.plan(e["goal"]) and len(e["plan"]) >= 1
        assert agent.policy.next_description(e["goal"], []) == join_plan(e["plan"])
    assert e2e["mean_plan_len"] == round(sum(len(e["plan"]) for e in eps) / 4, 2)
    # replayed one action at a time through the public agent, each episode takes the same actions and ends
    # the same way as in the evaluation
    dom = BabyAIDomain(cache, level="GoToLocal", demos=40)
    env = dom.make_env()
    for d, e in zip(dom.eval_demonstrations(4), eps):
        obs, _ = env.reset(options=dom.reset_options(d, 0))
        agent.reset(obs["mission"])
        n, ended = 0, False
        while not ended and (action := agent.act(obs)) is not None:
            obs, _, terminated, truncated, _ = env.step(action)
            n, ended = n + 1, terminated or truncated
        assert (n, dom.goal_satisfied(env)) == (e["actions"], e["success"])


@dataclass
class _Out:
    action: Any
    stop: bool


class _Controller:
    """pi_C stand-in: step k is the text "k"; the plan ends after `n` steps."""

    def __init__(self, n: int) -> None:
        self.n = n

    def next_descriptions(self, goals: list[str], prefixes: list[list[str]]) -> list[str]:
        return [str(len(p)) if len(p) < self.n else "" for p in prefixes]


class _TurnOnce:
    """pi_E stand-in: one turn left, then STOP (a step that never ends the episode)."""

    def start(self, description: str) -> list[bool]:
        return [True]

    def step(self, state: list[bool], *obs: Any, **_: Any) -> tuple[_Out, list[bool]]:
        return (_Out(ActionSpec("left"), False), []) if state else (_Out(None, True), state)


def test_the_plan_cap_is_the_domains(tmp_path: Path, s2s2s_run: tuple[Path, Path]) -> None:
    import sl3

    dom = BabyAIDomain(tmp_path, level="GoToLocal", demos=2)
    assert plan_cap(dom) == BabyAIDomain.max_plan_len > 30 > MAX_PLAN_LEN
    assert plan_cap(object()) == MAX_PLAN_LEN  # a domain that names no cap: ALFRED's
    run, cache = s2s2s_run
    assert sl3.load(run, data=cache).max_plan_len == BabyAIDomain.max_plan_len
    with pytest.raises(ValueError, match="max_plan_len"):
        Agent(SL3Policy(controller=_Controller(1), executor=_TurnOnce()), max_plan_len=0)
    # a 40-step plan in Minigrid: act() and the closed loop both write all 40 steps, one turn each
    n_steps = 40
    policy = SL3Policy(controller=_Controller(n_steps), executor=_TurnOnce())
    agent = Agent(policy, grounded=False, max_plan_len=plan_cap(dom))
    env = dom.make_env()
    obs, _ = env.reset(seed=dom.seed_base("eval") + 3)
    agent.reset(obs["mission"])
    acts = []
    while (action := agent.act(obs)) is not None:
        acts.append((agent.step_index, action.action))
        obs, _, terminated, truncated, _ = env.step(action)
        assert not (terminated or truncated)
    assert acts == [(k, "left") for k in range(n_steps)]
    tracked = _Tracked(dom.make_env())
    obs, _ = tracked.reset(seed=dom.seed_base("eval") + 3)
    plan, n = rollout_episode(agent, tracked, obs, max_subtask_steps=5)
    assert plan == [str(k) for k in range(n_steps)] and n == n_steps
    # the cap still ends a plan longer than it
    short = Agent(SL3Policy(controller=_Controller(n_steps), executor=_TurnOnce()), grounded=False, max_plan_len=25)
    obs, _ = tracked.reset(seed=dom.seed_base("eval") + 3)
    assert rollout_episode(short, tracked, obs, max_subtask_steps=5) == ([str(k) for k in range(25)], 25)
