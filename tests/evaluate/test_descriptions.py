"""`--descriptions gold|controller`: what pi_E executes in the teacher-forced protocols."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sl3.alfred.demos import build_demonstrations
from sl3.alfred.records import trajectory_from_dict
from sl3.evaluate.agent import Agent
from sl3.evaluate.offline import offline_subtasks
from sl3.policies.baselines import Seq2Seq2SeqPolicy, Seq2SeqPolicy, join_plan
from sl3.policies.sl3 import SL3Policy


class EchoController:
    def next_descriptions(self, goals: list[str], prefixes: list[list[str]]) -> list[str]:
        return [f"pi_C step {len(p)}" for p in prefixes]

    def plan(self, goal: str, max_len: int = 20) -> list[str]:
        return ["pi_C plan"]


class RecordingExecutor:
    def __init__(self) -> None:
        self.seen: list[str] = []

    def decode_segment(self, description: str, obs, max_steps=None, state=None):  # noqa: ANN001, ANN201
        self.seen.append(description)
        return []


class NoStore:
    def segment(self, episode_id: str, start: int, n: int) -> None:
        return None


@pytest.fixture(scope="module")
def demo(train_lines: list[str]):  # noqa: ANN201
    return build_demonstrations(trajectory_from_dict(json.loads(x)) for x in train_lines[:1])[0]


@pytest.mark.parametrize("source", ["controller", "gold"])
def test_sl3_executes_the_chosen_descriptions(demo, source: str) -> None:  # noqa: ANN001
    ex = RecordingExecutor()
    agent = Agent(SL3Policy(controller=EchoController(), executor=ex), descriptions=source)
    offline_subtasks(agent, [demo], NoStore())
    k = demo.num_segments
    want = list(demo.descriptions) if source == "gold" else [f"pi_C step {i}" for i in range(k)]
    assert ex.seen == want


def test_flat_policies_get_the_whole_task_text(demo) -> None:  # noqa: ANN001
    s2s = Agent(Seq2SeqPolicy(executor=RecordingExecutor()), descriptions="gold")
    s3 = Agent(Seq2Seq2SeqPolicy(controller=EchoController(), executor=RecordingExecutor()), descriptions="gold")
    assert s2s.step_description(demo, 2) == demo.goal
    assert s3.step_description(demo, 2) == join_plan(demo.descriptions)
    ctl = Agent(Seq2Seq2SeqPolicy(controller=EchoController(), executor=RecordingExecutor()))
    assert ctl.step_description(demo, 2) == join_plan(["pi_C plan"])


def test_unknown_source_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError):
        Agent(SL3Policy(), descriptions="oracle")
