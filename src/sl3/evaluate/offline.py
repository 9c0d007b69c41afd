"""Offline evaluation (DESIGN.md §5; paper Table 3): subtask accuracy, plan accuracy, segmentation.

- offline subtask accuracy: for each gold subtask of a held-out demo, pi_E is given that subtask's
  description from pi_C (teacher-forced on the gold plan prefix) and the gold observations, decodes greedily
  until STOP; the subtask counts when the decoded sequence equals the gold one exactly (classes compared);
- plan accuracy: pi_C's greedy plan against the gold sequence (per step, per plan);
- segmentation: the trained pi_E's DP alignment of each demo's actions to its gold descriptions.
"""

from __future__ import annotations

import sys
from typing import Any, Sequence

from tqdm.auto import tqdm

from sl3.alfred.demos import Demonstration
from sl3.evaluate.agent import Agent
from sl3.evaluate.metrics import plan_accuracy, subtask_match, summarise_by_type
from sl3.segment.dp import max_alignment
from sl3.segment.metrics import segmentation_metrics
from sl3.train.examples import demo_specs


def offline_subtasks(agent: Agent, demos: Sequence[Demonstration], store: Any) -> dict[str, Any]:
    results: list[tuple[str, bool]] = []
    ex = agent.executor
    for d in tqdm(demos, desc="offline subtasks", file=sys.stderr, unit="demo"):
        specs = demo_specs(d)
        cuts = [0, *d.gold_boundaries, len(specs)]
        for k, sg in enumerate(d.trajectory.subgoals):
            a, b = cuts[k], cuts[k + 1]
            gold = specs[a:b]
            if agent.variant == "seq2seq2seq" or agent.variant == "seq2seq":
                # flat executors never stop after one subtask: score their first (b - a) actions
                desc = agent.first_description(d.goal, d.descriptions[:k])
                pred = ex.decode_segment(desc, store.segment(d.trajectory.task_id, a, b - a), max_steps=b - a)
                results.append((sg.action, subtask_match(pred, gold)))
                continue
            desc = agent.first_description(d.goal, d.descriptions[:k])
            pred = ex.decode_segment(desc, store.segment(d.trajectory.task_id, a, b - a))
            results.append((sg.action, subtask_match(pred, gold)))
    return summarise_by_type(results)


def plan_metrics(agent: Agent, demos: Sequence[Demonstration], batch: int = 32) -> dict[str, Any]:
    if agent.variant == "seq2seq":
        return {"note": "seq2seq has no controller"}
    preds: list[list[str]] = []
    for i in tqdm(range(0, len(demos), batch), desc="plans", file=sys.stderr, unit="batch"):
        preds.extend(agent.controller.plans([d.goal for d in demos[i : i + batch]]))
    return plan_accuracy(preds, [list(d.descriptions) for d in demos])


def dp_segmentation(executor: Any, demos: Sequence[Demonstration], store: Any, max_len: int) -> dict[str, Any]:
    pred, gold, ns = [], [], []
    infeasible = 0
    for d in tqdm(demos, desc="segmentation DP", file=sys.stderr, unit="demo"):
        n, m = len(d.actions), len(d.descriptions)
        scores = executor.score_segments(list(d.descriptions), list(demo_specs(d)),
                                         store.demo(d.trajectory.task_id), max_len=max_len)
        ali = max_alignment(scores[None], [n], [m], max_len=max_len)
        if not bool(ali.feasible[0]):
            infeasible += 1
            continue
        pred.append(ali.boundaries(0))
        gold.append(list(d.gold_boundaries))
        ns.append(n)
    out = segmentation_metrics(pred, gold, ns)
    out["infeasible"] = infeasible
    return {k: round(v, 4) if isinstance(v, float) else v for k, v in out.items()}
