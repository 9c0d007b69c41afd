"""Training configuration: one dataclass, three presets, saved resolved as JSON in the run directory.

Presets (issue 6):
- `quick`: tiny backbone, a 2,000-demonstration subset of train, 2 iterations (under 15 min on 2 CPU cores);
- `default`: tiny backbone, all of train;
- `paper`: minilm backbone (the stand-in for the paper's T5-small), all of train.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sl3.errors import UsageError

@dataclass
class TrainConfig:
    preset: str = "quick"
    variant: str = "sl3"  # the policy (sl3.policies registry): sl3 | seq2seq | seq2seq2seq
    domain: str = "alfred"  # the domain (sl3.domain.registry) the run trains on
    backbone: str = "tiny"  # tiny | minilm | hf:PATH
    pretrained: bool = True  # False: --no-pretrain
    no_latent: bool = False  # update only on annotated demonstrations
    gold_alignments: bool = False  # segment with ALFRED's high_idx instead of HMM / DP
    fraction: float = 0.1  # annotated fraction of the (trajectory, annotation) pairs
    dev_fraction: float = 0.1  # fraction of floor plans held out of train for early stopping
    iterations: int = 2  # T of Algorithm 1
    seed: int = 0
    max_demos: int | None = 2000  # subset of train demonstrations (whole trajectories), None = all
    data: str | None = None  # data directory (None: --data / $SL3_DATA / default)
    # optimisation (paper Appendix C: AdamW, weight decay 0.01, eps 1e-8; lr 1e-4 for pretrained backbones)
    lr: float = 1e-3
    weight_decay: float = 0.01
    batch_size: int = 32
    max_epochs: int = 8
    patience: int = 2  # early stopping on the dev split's loss
    q_epochs: int = 8
    q_init_epochs: int = 20  # q's initialisation on the annotated demos (cheap, and every label depends on it)
    controller_epochs: int = 8
    # model sizes and the segmentation DP
    d_model: int = 128
    layers: int = 2
    action_mode: str = "compact"  # compact | text
    max_segment_len: int = 40  # L of the DP
    # at t > 1 also align unannotated demos to pi_C's plan for their goal, keep the likelier (sl3.train.sl3).
    # Off by default: measured on the quick preset it lowered the unannotated segmentation accuracy (the
    # joint likelihood favours plans with fewer steps), see docs/training.md.
    relabel_with_plans: bool = False
    # segment the dev demos by the DP too (else they keep their first segmentation; only early stopping sees them)
    dp_dev: bool = True
    # q's fit in the last iteration changes no label of this run (none follows); False saves its time
    final_q_update: bool = True
    hmm_config: str = "default"
    dropout: float = 0.1
    device: str = "cpu"
    num_threads: int | None = None

    def validate(self) -> None:
        from sl3.policies import policy_names

        if self.variant not in policy_names():
            raise UsageError(f"--variant {self.variant!r}: expected one of {', '.join(policy_names())}")
        if not 0.01 <= self.fraction <= 1.0:
            raise UsageError(f"--fraction must be in [0.01, 1.0], got {self.fraction}")
        if self.iterations < 1:
            raise UsageError(f"--iterations must be >= 1, got {self.iterations}")
        if not (self.backbone in ("tiny", "minilm") or self.backbone.startswith("hf:")):
            raise UsageError(f"--backbone {self.backbone!r}: expected tiny, minilm or hf:PATH")
        if self.action_mode not in ("compact", "text"):
            raise UsageError(f"action_mode {self.action_mode!r}: expected compact or text")
        if self.max_demos is not None and self.max_demos < 10:
            raise UsageError(f"max_demos must be >= 10, got {self.max_demos}")

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "TrainConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise UsageError(f"unknown training config keys {sorted(unknown)}")
        return cls(**d)

    def save(self, path: Path) -> None:
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.to_json(), indent=1))
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path) -> "TrainConfig":
        try:
            return cls.from_json(json.loads(Path(path).read_text()))
        except (OSError, json.JSONDecodeError) as exc:
            raise UsageError(f"{path}: cannot read the run's config ({exc})") from None


PRESETS: dict[str, dict[str, Any]] = {
    "quick": dict(preset="quick", backbone="tiny", max_demos=2000, iterations=2, max_epochs=3, q_epochs=1,
                  controller_epochs=8, d_model=64, layers=1, batch_size=32, final_q_update=False, lr=3e-3,
                  dp_dev=False),
    "default": dict(preset="default", backbone="tiny", max_demos=None, iterations=3, max_epochs=10,
                    q_epochs=8, controller_epochs=8),
    "paper": dict(preset="paper", backbone="minilm", max_demos=None, iterations=3, lr=1e-4, max_epochs=10,
                  q_epochs=8, controller_epochs=8, action_mode="text", batch_size=16),
    # a micro-run for tests and smoke checks: about 60 demonstrations
    "micro": dict(preset="micro", backbone="tiny", max_demos=48, iterations=2, max_epochs=3, q_epochs=3,
                  controller_epochs=3, q_init_epochs=6, d_model=32, layers=1, batch_size=16, fraction=0.3, patience=3, lr=3e-3),
}


def preset_config(name: str, **overrides: Any) -> TrainConfig:
    if name not in PRESETS:
        raise UsageError(f"--preset {name!r}: expected one of {', '.join(PRESETS)}")
    values = dict(PRESETS[name])
    values.update({k: v for k, v in overrides.items() if v is not None})
    cfg = TrainConfig(**values)
    cfg.validate()
    return cfg
