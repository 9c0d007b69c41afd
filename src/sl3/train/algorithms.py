"""A policy's training algorithm by name, and the phases a run of a config goes through (its last one
done = the run is finished). Apart from sl3.train.run so that the run directory's validation
(sl3.train.run_files) can know the phases without importing the entry point that uses it."""

from __future__ import annotations

from sl3.policies import policy_class
from sl3.train.sl3 import SL3Trainer
from sl3.train.whole_demo import WholeDemoTrainer

# A policy's `algorithm` -> the trainer that runs it.
ALGORITHMS = {"sl3": SL3Trainer, "whole_demo": WholeDemoTrainer}


def phases(cfg) -> list[str]:  # noqa: ANN001 - a TrainConfig
    """The phases of a run of this config, in order."""
    return ALGORITHMS[policy_class(cfg.algorithm.policy).algorithm].phases(cfg)
