"""Range and type rules of every numeric and device field of a TrainConfig, checked by TrainConfig.validate.

The same rules hold whatever set the field: a preset, a short flag (`--epochs 0`), a nested flag
(`--model.dropout=1.5`, parsed by draccus) or a run's config.json edited by hand. Each broken rule is one
UsageError naming the field as its `--section.field` flag. The device is checked apart (`require_device`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from sl3.errors import UsageError
from sl3.train.devices import check_device


@dataclass(frozen=True)
class Rule:
    """field (dotted), kind ("int" or "float"), the allowed interval, and whether None is allowed."""

    field: str
    kind: str
    low: float
    high: float = math.inf
    optional: bool = False
    low_open: bool = False
    high_open: bool = False

    def check(self, value: Any) -> str | None:
        """What is wrong with `value`, or None."""
        if value is None:
            return None if self.optional else "must be set"
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (
            self.kind == "int" and not isinstance(value, int)
        ):
            return f"must be {'an integer' if self.kind == 'int' else 'a number'}, got {value!r}"
        if isinstance(value, float) and not math.isfinite(value):
            return f"must be finite, got {value!r}"
        if value < self.low or value > self.high or (self.low_open and value == self.low) or (
            self.high_open and value == self.high
        ):
            return f"must be in {self._interval()}, got {value!r}"
        return None

    def _interval(self) -> str:
        hi = "inf" if math.isinf(self.high) else f"{self.high:g}"
        return f"{'(' if self.low_open else '['}{self.low:g}, {hi}{')' if self.high_open or math.isinf(self.high) else ']'}"


RULES: tuple[Rule, ...] = (
    Rule("seed", "int", 0),
    Rule("num_threads", "int", 1, optional=True),
    Rule("model.d_model", "int", 1),
    Rule("model.layers", "int", 1),
    Rule("model.n_heads", "int", 1, optional=True),
    Rule("model.d_ff", "int", 1, optional=True),
    Rule("model.dropout", "float", 0.0, 1.0, high_open=True),
    Rule("model.max_segment_len", "int", 1),
    Rule("algorithm.label_beam", "int", 1, 16),
    Rule("algorithm.nav_recovery", "int", 0, 16),
    Rule("model.max_description_len", "int", 1, optional=True),
    Rule("model.executor_max_steps", "int", 1, optional=True),
    Rule("optim.lr", "float", 0.0, optional=True, low_open=True),
    Rule("optim.tiny_lr", "float", 0.0, low_open=True),
    Rule("optim.pretrained_lr", "float", 0.0, low_open=True),
    Rule("optim.weight_decay", "float", 0.0),
    Rule("optim.batch_size", "int", 1),
    Rule("optim.whole_demo_batch_size", "int", 1, optional=True),
    Rule("optim.max_epochs", "int", 1),
    Rule("optim.patience", "int", 1),
    Rule("optim.q_epochs", "int", 1),
    Rule("optim.q_init_epochs", "int", 1),
    Rule("optim.controller_epochs", "int", 1),
    Rule("optim.action_balance", "float", 0.0, 1.0),
    Rule("algorithm.iterations", "int", 1),
    Rule("data.fraction", "float", 0.01, 1.0, optional=True),
    Rule("data.dev_fraction", "float", 0.0, 1.0, high_open=True),
    Rule("data.max_demos", "int", 10, optional=True),
)
BOOLS = ("model.pretrained", "algorithm.no_latent", "algorithm.gold_alignments", "algorithm.relabel_with_plans",
         "algorithm.dp_dev", "algorithm.final_q_update", "algorithm.replayed_runs", "model.goal_attention",
         "model.goal_match", "model.q_view", "data.object_memory")  # fmt: skip
STRINGS = ("preset", "device", "model.backbone", "algorithm.policy", "algorithm.hmm", "algorithm.segment_count",
           "model.q_view_segments", "data.domain")


def _get(cfg: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        cfg = getattr(cfg, part)
    return cfg


def check_fields(cfg: Any) -> None:
    """Raise UsageError at the first field of `cfg` (a TrainConfig) that breaks its rule."""
    for name in STRINGS:
        if not isinstance(_get(cfg, name), str) or not _get(cfg, name).strip():
            raise UsageError(f"--{name} must be a non-empty string, got {_get(cfg, name)!r}")
    for name in BOOLS:
        if not isinstance(_get(cfg, name), bool):
            raise UsageError(f"--{name} must be true or false, got {_get(cfg, name)!r}")
    for rule in RULES:
        problem = rule.check(_get(cfg, rule.field))
        if problem:
            raise UsageError(f"--{rule.field} {problem}")
    m = cfg.model
    if not isinstance(m.drop_features, str):
        raise UsageError(f"--model.drop_features must be comma-separated feature group names, got {m.drop_features!r}")
    if m.n_heads is not None and m.d_model % m.n_heads:
        raise UsageError(f"--model.n_heads={m.n_heads} must divide --model.d_model={m.d_model}")
    if cfg.data.dir is not None and (not isinstance(cfg.data.dir, str) or not cfg.data.dir.strip()):
        raise UsageError(f"--data.dir must be a directory name or null, got {cfg.data.dir!r}")


def require_device(cfg: Any) -> None:
    """The config's device exists here. Not part of validate: a run trained on a GPU is still read (and
    evaluated on the cpu) on a machine without one; only training on it needs the device."""
    try:
        check_device(cfg.device)
    except ValueError as exc:
        raise UsageError(f"--device: {exc}") from None
