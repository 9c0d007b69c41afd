"""BabyAI end to end through the same commands as ALFRED: `sl3 train --domain babyai` (the micro preset on
GoToLocal), `sl3 evaluate --json` (closed loop in Minigrid), `sl3 plan`, `sl3.load` acting in the env; and the
closed loop itself against scripted agents whose outcome is known (the expert's own actions succeed, an
agent that stops at once fails)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import torch

from sl3.cli import main
from sl3.domains.babyai import BabyAIDomain
from sl3.evaluate.agent import Agent
from sl3.evaluate.closed_loop import _Tracked, end_to_end, online_steps, rollout_episode


@dataclass
class _Out:
    action: Any
    stop: bool


class _ScriptedExecutor:
    """pi_E that plays the expert's actions of the segment its description names, then STOP."""

    def __init__(self, segments: dict[str, list[Any]]) -> None:
        self.segments = segments

    def start(self, description: str) -> list[Any]:
        return list(self.segments.get(description, []))

    def step(self, state: list[Any], *obs: torch.Tensor, **kw: Any) -> tuple[_Out, list[Any]]:
        if not state:
            return _Out(None, True), state
        return _Out(state[0], False), state[1:]


class _ScriptedPolicy:
    flat = False
    forces_prefix = False
    segments = True
    name = "scripted"

    def __init__(self, plans: dict[str, list[str]], executor: _ScriptedExecutor) -> None:
        self.plans, self.executor, self.controller = plans, executor, None

    def next_description(self, goal: str, plan: list[str]) -> str | None:
        steps = self.plans[goal]
        return steps[len(plan)] if len(plan) < len(steps) else None

    def describe(self, goal: str, prefix: list[str]) -> str:
        return self.plans[goal][len(prefix)]

    def start_executor(self, description: str, *prefix: Any) -> list[Any]:
        return self.executor.start(description)


def _scripted(demos: list[Any], lazy: bool = False) -> Agent:
    plans, segs = {}, {}
    for d in demos:
        names = [f"{d.episode_id} step {k}" for k in range(d.num_segments)]
        plans[d.goal] = names
        for k, name in enumerate(names):
            segs[name] = [] if lazy else [a for a, g in zip(d.actions, d.gold_segments) if g == k]
    return Agent(_ScriptedPolicy(plans, _ScriptedExecutor(segs)), grounded=False)  # type: ignore[arg-type]


def test_closed_loop_scores_the_expert_as_success_and_a_stopping_agent_as_failure(tmp_path: Path) -> None:
    dom = BabyAIDomain(tmp_path, level="GoToSeq", demos=2)
    demos = [d for d in dom.eval_demonstrations(4)]
    demos = [d for i, d in enumerate(demos) if d.goal not in {e.goal for e in demos[:i]}]  # one plan per goal
    expert = end_to_end(_scripted(demos), dom, demos, max_subtask_steps=200)
    assert expert["success_rate"]["rate"] == 1.0 and expert["success_rate"]["n"] == len(demos)
    assert [e["actions"] for e in expert["episodes"]] == [len(d.actions) for d in demos]
    lazy = end_to_end(_scripted(demos, lazy=True), dom, demos, max_subtask_steps=200)
    assert lazy["success_rate"]["rate"] == 0.0 and lazy["mean_actions"] == 0
    # per step: the expert's segment from the expert's state meets every testable step
    steps = online_steps(_scripted(demos), dom, demos, dom.observations(demos, tmp_path), max_subtask_steps=200)
    assert steps["pooled"]["rate"] == 1.0 and steps["pooled"]["n"] > 0 and steps["unmeasured_steps"] > 0
    assert set(steps["by_step_type"]) <= {"goto", "open", "pickup", "drop", "putnext", "unlock", "close"}
    # the episode ends where the env ends it: no action after the mission is done
    env = _Tracked(dom.make_env())
    obs, _ = env.reset(options=dom.reset_options(demos[0], 0))
    plan, n = rollout_episode(_scripted(demos), env, obs, 200)
    assert env.done and n == len(demos[0].actions)


@pytest.fixture(scope="module")
def micro_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("babyai")
    run, cache = root / "run", root / "cache"
    torch.set_num_threads(1)
    rc = main(["train", "--domain", "babyai", "--level", "GoToLocal", "--demos", "40", "--preset", "micro",
               "--epochs", "1", "--out", str(run), "--data", str(cache)])
    assert rc == 0
    return run, cache


def test_micro_preset_trains_on_gotolocal_through_sl3_train(micro_run: tuple[Path, Path]) -> None:
    run, _ = micro_run
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["data"]["domain"] == "babyai" and cfg["data"]["level"] == "GoToLocal" and cfg["data"]["demos"] == 40
    assert cfg["data"]["max_demos"] is None
    # BabyAI's default: the unannotated demos' segments come from the boundary model
    assert (cfg["algorithm"]["segment_count"], cfg["model"]["max_segment_len"]) == ("model", 64)
    records = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["phase"] for r in records if r.get("event") == "done"][-1] == "end"
    seg = [r for r in records if r.get("event") == "segmentation"]
    assert seg and seg[0]["unannotated"]["n_demos"] > 0
    assert [r["phase"] for r in records if r.get("event") == "boundary_segmentation"] == ["it2.segment"]
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest  # the split was made


def test_evaluate_json_gives_end_to_end_in_minigrid(micro_run: tuple[Path, Path], tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    run, cache = micro_run
    out = tmp_path / "eval.json"
    assert main(["evaluate", "--run", str(run), "--data", str(cache), "--limit", "3", "--json", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    e2e = res["end_to_end"]
    assert e2e["success_rate"]["n"] == 3 and len(e2e["episodes"]) == 3
    assert e2e["success_rate"]["rate"] == sum(e["success"] for e in e2e["episodes"]) / 3
    lo, hi = e2e["success_rate"]["ci95"]
    assert 0 <= lo <= e2e["success_rate"]["rate"] <= hi <= 1
    assert res["segmentation"]["n_demos"] + res["segmentation"]["infeasible"] == 3
    assert "by_step_type" in res["online"]
    # `sl3 plan` prints pi_C's greedy plan: the one the evaluation's first episode started with
    capsys.readouterr()
    first = e2e["episodes"][0]
    assert main(["plan", first["goal"], "--run", str(run), "--json"]) == 0
    plan = json.loads(capsys.readouterr().out)["plan"]
    assert plan[: len(first["plan"])] == first["plan"][: len(plan)]


def test_sl3_load_acts_in_the_minigrid_env(micro_run: tuple[Path, Path]) -> None:
    import sl3

    run, cache = micro_run
    agent = sl3.load(run, data=cache)
    assert agent.policy.compose is False  # composed plans are ALFRED's default only, where they were measured
    dom = BabyAIDomain(cache, level="GoToLocal", demos=40)
    env = dom.make_env()
    obs, _ = env.reset(seed=dom.seed_base("eval") + 7)
    agent.reset(obs["mission"])
    n = 0
    while (action := agent.act(obs)) is not None:
        obs, reward, terminated, truncated, _ = env.step(action)
        n += 1
        if terminated or truncated:
            break
    assert agent.steps and n <= env.env.unwrapped.max_steps
    assert dom.goal_satisfied(env) == (reward > 0 if n else False)


@pytest.mark.parametrize("flags, expected", [
    ([], ("model", 64)),
    (["--algorithm.segment_count=labels"], ("labels", 64)),  # the user's choice is kept
    (["--model.max_segment_len=80"], ("model", 80)),
])
def test_babyai_runs_take_the_domains_training_defaults_unless_told(flags: list[str],
                                                                     expected: tuple[str, int]) -> None:
    from sl3.cli import build_parser
    from sl3.cli.train import config_from_args

    args, extra = build_parser().parse_known_args(["train", "--domain", "babyai", "--level", "GoToLocal",
                                                   "--preset", "micro", "--out", "unused", *flags])
    args.config_flags = extra
    cfg = config_from_args(args)
    assert (cfg.algorithm.segment_count, cfg.model.max_segment_len) == expected
    assert cfg.data.object_memory is False
