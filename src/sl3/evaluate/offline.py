"""Offline evaluation (docs/design.md §5; paper Table 3): subtask accuracy, plan accuracy, segmentation.

- offline subtask accuracy: for each gold subtask of a held-out demo, pi_E is given that subtask's
  description from pi_C (teacher-forced on the gold plan prefix) and the gold observations, decodes greedily
  until STOP; the subtask counts when the decoded sequence equals the gold one exactly (classes compared);
  a flat executor (`Policy.forces_prefix`) is first forced on the gold actions and observations before
  the subtask;
- plan accuracy: pi_C's greedy plan against the gold sequence (per step, per plan);
- segmentation: the trained pi_E's DP alignment of each demo's actions to its gold descriptions.
"""

from __future__ import annotations

from typing import Any, Sequence

from sl3.alfred.demos import Demonstration
from sl3.evaluate.agent import Agent
from sl3.evaluate.metrics import plan_accuracy, subgoal_plan_accuracy, subtask_match, summarise_by_type
from sl3.logs import progress
from sl3.segmentation.metrics import segmentation_metrics


def offline_subtasks(agent: Agent, demos: Sequence[Demonstration], store: Any) -> dict[str, Any]:
    results: list[tuple[str, bool]] = []
    ex = agent.executor
    for d in progress(demos, desc="offline subtasks", unit="demo"):
        specs = d.actions
        cuts = [0, *d.gold_boundaries, len(specs)]
        for k, sg in enumerate(d.trajectory.subgoals):
            a, b = cuts[k], cuts[k + 1]
            desc = agent.step_description(d, k)
            # flat executors (the baselines) never stop after one subtask: score their first b - a actions
            limit = b - a if agent.policy.flat else None
            # a flat executor continues the task: the gold prefix (actions and observations) is forced first
            state = (agent.policy.start_executor(desc, store.segment(d.episode_id, 0, a), specs[:a])
                     if agent.policy.forces_prefix else None)
            pred = ex.decode_segment(desc, store.segment(d.episode_id, a, b - a), max_steps=limit, state=state)
            results.append((sg.action, subtask_match(pred, specs[a:b])))
    return summarise_by_type(results)


def plan_metrics(agent: Agent, demos: Sequence[Demonstration], batch: int = 32) -> dict[str, Any]:
    if agent.controller is None:
        return {"note": f"{agent.policy.name} has no controller"}
    preds: list[list[str]] = []
    for i in progress(range(0, len(demos), batch), desc="plans", unit="batch"):
        preds.extend(agent.controller.plans([d.goal for d in demos[i : i + batch]]))
    out = plan_accuracy(preds, [list(d.descriptions) for d in demos])
    out["against_subgoals"] = subgoal_plan_accuracy(
        preds, [[(s.action, tuple(s.args)) for s in d.trajectory.subgoals] for d in demos])
    return out


def dp_segmentation(executor: Any, demos: Sequence[Demonstration], store: Any, max_len: int) -> dict[str, Any]:
    from sl3.train.sl3 import dp_align

    pred, gold, ns = [], [], []
    infeasible = 0
    for d in progress(demos, desc="segmentation DP", unit="demo"):
        _, b = dp_align(executor, d, d.descriptions, store.demo(d.episode_id), max_len)
        if b is None:
            infeasible += 1
            continue
        pred.append(list(b))
        gold.append(list(d.gold_boundaries))
        ns.append(len(d.actions))
    out = segmentation_metrics(pred, gold, ns)
    out["infeasible"] = infeasible
    return {k: round(v, 4) if isinstance(v, float) else v for k, v in out.items()}
