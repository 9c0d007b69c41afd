"""The paper's baselines (§4 "Baselines and comparisons"), trained with the same machinery as (SL)^3.

- seq2seq: a flat goal-conditioned policy pi(a | o, g) on the (goal, demonstration) pairs of D and D_ann,
  parameterised like pi_E: the "description" is the goal and the one segment is the whole demonstration.
- seq2seq2seq: pi_C trained on the annotated plans, and pi_E mapping the *complete* description sequence
  to the *complete* action sequence (annotated demos only; no alignment, no segmentation).
At evaluation both run through the same hierarchical interface: seq2seq's controller is the identity
(the plan is the goal itself), seq2seq2seq's executor is given the whole plan joined into one text.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from sl3.alfred.demos import Demonstration
from sl3.train.checkpoint import MetricsLog, RunState
from sl3.train.distributed import World, barrier
from sl3.train.examples import PlanExample, SegmentExample, demo_specs
from sl3.train.fit import FitSettings, fit
from sl3.train.setup import RunData, RunModels, save_models
from sl3.train.sl3 import controller_ll, executor_ll, phase_seed, seed_everything

PLAN_JOINER = " ; "


def join_plan(plan: Sequence[str]) -> str:
    """seq2seq2seq's executor input: the whole plan as one text."""
    return PLAN_JOINER.join(plan)


def whole_demo_example(d: Demonstration, description: str) -> SegmentExample:
    return SegmentExample(description, demo_specs(d), d.trajectory.task_id, 0)


@dataclass
class BaselineTrainer:
    data: RunData
    models: RunModels
    run_dir: Path
    world: World
    log: MetricsLog

    def settings(self, seed: int, epochs: int) -> FitSettings:
        c = self.data.config
        return FitSettings(lr=c.lr, weight_decay=c.weight_decay, batch_size=max(4, c.batch_size // 4),
                           max_epochs=epochs, patience=c.patience, seed=seed)

    def run(self, state: RunState, stop_after: str | None = None) -> None:
        phase = "update"
        if phase in state.done:
            return
        d = self.data
        cfg = d.config
        seed = phase_seed(cfg.seed, phase)
        seed_everything(seed)
        if cfg.variant == "seq2seq":
            train = [whole_demo_example(x, x.goal) for x in d.train_demos]
            dev = [whole_demo_example(x, x.goal) for x in d.dev_demos]
        else:
            ann = [x for x in d.train_demos if x.demo_id in d.annotated_ids]
            dev_ann = [x for x in d.dev_demos if x.demo_id in d.annotated_ids]
            train = [whole_demo_example(x, join_plan(x.descriptions)) for x in ann]
            dev = [whole_demo_example(x, join_plan(x.descriptions)) for x in dev_ann]
            fit(self.models.controller, controller_ll, [PlanExample(x.goal, x.descriptions) for x in ann],
                [PlanExample(x.goal, x.descriptions) for x in dev_ann], self.settings(seed + 1, cfg.controller_epochs),
                "pi_C", self.log, self.world, phase)
        if self.world.is_main:
            print(f"[{phase}] {cfg.variant}: {len(train)} whole-demonstration examples", file=sys.stderr)
        fit(self.models.executor, executor_ll(d.store), train, dev, self.settings(seed + 2, cfg.max_epochs),
            "pi_E", self.log, self.world, phase)
        if self.world.is_main:
            save_models(self.models, self.run_dir)
            state.done.append(phase)
            state.save(self.run_dir)
        barrier(self.world)
