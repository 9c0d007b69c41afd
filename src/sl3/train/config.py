"""Training configuration: nested sections, every check of every field, the presets and the CLI's aliases.

A run's `config.json` is the whole, resolved `TrainConfig`: nothing about a run is decided by a rule that
file does not show. Sections:

- `model`: sizes of pi_C, pi_E and the proposal model q (paper §4 "Modeling details", Appendix C);
- `optim`: AdamW and the epochs of each update phase (paper Appendix C);
- `algorithm`: the policy (`sl3.policies`) and Algorithm 1's knobs and ablations (paper §3, §4);
- `data`: the domain, its data directory, the annotated fraction and the subset.

Fields left None are derived by `resolve` (the rule beside each field) before the config is saved.
Flags are parsed from these dataclasses by draccus (lerobot's configuration library: nested dataclasses,
`--section.field=value`, JSON/YAML files as defaults); the familiar short flags (`--fraction`, `--epochs`,
...) are aliases of fields (`ALIASES`, `SWITCHES`), which `sl3 train` reads from here.

Every rule a field must keep is written once, here (`RULES`, `BOOLS`, `STRINGS`, `TrainConfig.validate`):
the same rule holds whatever set the field, a preset, a short flag (`--epochs 0`), a nested flag
(`--model.dropout=1.5`) or a run's config.json edited by hand, and each broken rule is one UsageError
naming the field as its `--section.field` flag. The device is checked apart (`require_device`): a run
trained on a GPU is still read on a machine without one.

Presets (`--preset`, `preset_names()`):
- `quick`: tiny backbone, a 4,000-demonstration subset of train, 2 iterations (about 14 min on 2 CPU cores);
- `default`: tiny backbone (d_model 64, 2 layers), all of train, sized for about 2 h on 2 CPU cores;
- `paper`: minilm backbone (the stand-in for the paper's T5-small), all of train;
- `micro`: about 50 demonstrations, for tests and smoke checks.

Switches that were measured and dropped are gone from the sections; a run directory written before keeps
loading when they hold their old off value (`RETIRED`), and names the commit to check out when one was on.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import draccus

from sl3.errors import UsageError
from sl3.io import atomic_write_text, read_json

ACTION_MODES = ("compact", "text")
HMM_CONFIGS = ("default", "paper")
SEGMENT_COUNTS = ("labels", "model")
Q_VIEW_SEGMENTS = ("all", "navigation")
DEV_SPLITS = ("unseen", "seen")
# autocast of the forward passes (`optim.precision`); the dtypes are sl3.train.fit's
PRECISIONS = ("fp32", "bf16", "fp16")


@dataclass
class ModelConfig:
    backbone: str = "tiny"  # tiny | minilm | hf:PATH
    pretrained: bool = True  # False: the no-pretrain ablation (same architecture, random init)
    d_model: int = 128
    layers: int = 2  # encoder and decoder layers of the tiny backbone
    n_heads: int | None = None  # None: 4 when d_model is a multiple of 4, else 1
    d_ff: int | None = None  # None: 4 * d_model
    dropout: float = 0.1
    action_mode: str | None = None  # compact | text; None: compact for tiny, text for pretrained backbones
    max_segment_len: int = 40  # L of the alignment DP
    max_description_len: int | None = None  # pi_E's description tokens; None: the policy's (sl3 64, flat 128)
    executor_max_steps: int | None = None  # pi_E's decoding budget; None: the policy's (sl3 100, flat 300)
    # pi_E pools the observed objects the step's description names, by the domain's reading of its words
    goal_match: bool = False
    # q also reads what the agent sees where the segment ends, in the domain's words (sl3.models.proposal)
    q_view: bool = False
    # which segments q sees the view of (with q_view): "all", or "navigation" (only segments made of the domain's
    # navigation actions, where the walk ends facing its target; docs/training.md, "What q reads")
    q_view_segments: str = "all"


@dataclass
class OptimConfig:
    lr: float | None = None  # None: tiny_lr for the tiny backbone, pretrained_lr for the others
    tiny_lr: float = 1e-3
    pretrained_lr: float = 1e-4  # paper Appendix C
    weight_decay: float = 0.01
    batch_size: int = 32
    whole_demo_batch_size: int | None = None  # flat baselines; None: max(4, batch_size // the policy's divisor)
    max_epochs: int = 8  # pi_E's epochs in the first update phase (and in every one, without refit_epochs)
    # pi_E's epochs in the update phases after the first, whose fit starts from the previous iteration's model
    # (None: max_epochs); a fit keeps its best epoch, so a cap at the epoch early stopping would keep changes
    # no weight (docs/experiments/2026-12-21-default-refit-epochs.md)
    refit_epochs: int | None = None
    patience: int = 2  # early stopping on the dev split's loss
    q_epochs: int = 8
    q_init_epochs: int = 20  # q's initialisation on the annotated demos (cheap, and every label depends on it)
    controller_epochs: int = 8
    # batches of examples of similar length (sl3.train.fit); False: uniformly random batches, as runs
    # written before this field existed were trained
    bucket_by_length: bool = True
    # autocast of the forward passes in training and DP scoring (sl3.train.fit): fp32 | bf16 | fp16 (CUDA)
    precision: str = "fp32"
    # a fit's checkpoint inside an epoch at least this often, in minutes (0: at epochs' ends only); a stop
    # (Ctrl-C, SIGTERM) writes one at the batch it ends; either way --resume reaches the uninterrupted weights
    checkpoint_minutes: float = 10.0


@dataclass
class AlgorithmConfig:
    policy: str = "sl3"  # sl3.policies registry: sl3 | seq2seq | seq2seq2seq
    iterations: int = 2  # T of Algorithm 1
    no_latent: bool = False  # update only on annotated demonstrations
    gold_alignments: bool = False  # segment with the domain's gold segments instead of HMM / DP
    hmm: str = "default"  # first segmentation: default | paper (sl3.train.sl3.hmm_config)
    # segment the dev demos by the DP too (else they keep their first segmentation; only early stopping sees them)
    dp_dev: bool = True
    # q's fit in the last iteration changes no label of this run (none follows); False saves its time
    final_q_update: bool = True
    # how an unannotated demo's number of segments is chosen at t > 1: "labels" (the paper: the DP aligns it to
    # the labels it has, so the HMM's count stays), "model" (a boundary model fit to the annotated demos'
    # alignments segments it, sl3.segmentation.boundary_model). Measured in docs/training.md, "The latent loop"
    segment_count: str = "labels"


@dataclass
class DataConfig:
    domain: str = "alfred"  # sl3.interface.registry
    dir: str | None = None  # data directory (None: --data / $SL3_DATA / default)
    fraction: float | None = None  # annotated fraction; None: the policy's (0.1; 1.0 for the baselines, as the paper)
    dev_fraction: float = 0.1  # fraction of groups (ALFRED: floor plans) held out of train for early stopping
    # "unseen": the dev fraction is of groups (dev floor plans unseen in training); "seen": of episodes from
    # every group (docs/training.md, "Early stopping on which split")
    dev_split: str = "unseen"
    max_demos: int | None = 2000  # subset of train demonstrations (whole episodes), None = all
    # observations also list what the agent saw earlier in the episode (ALFRED: sl3.sim.observation, "Object
    # memory"); a setting of the domain, so training and evaluation build the same observations
    object_memory: bool = False
    # BabyAI (sl3.domains.babyai): the level ("GoToSeq"), how many bot demonstrations, and the seed whose
    # block of episode seeds they are drawn from; None / unset for domains without levels (ALFRED)
    level: str | None = None
    demos: int | None = None
    demo_seed: int = 0

    def evaluation_data(self, data: str | None) -> str | None:
        """The data an evaluation of the run reads: `data` when given; else, for a domain other than ALFRED (a
        demonstrations file, BabyAI's generated episodes), what the run was trained on. ALFRED resolves its data
        directory as every command does (--data, $SL3_DATA, ...), since a run's recorded one may be another
        machine's."""
        return data if data is not None or self.domain == "alfred" else self.dir

    def domain_settings(self, data_dir: str | None) -> dict[str, Any]:
        """The keyword arguments of `sl3.interface.registry.make` for this run's domain on `data_dir`."""
        out: dict[str, Any] = {"data_dir": data_dir, **({"object_memory": True} if self.object_memory else {})}
        if self.level is not None:
            out.update(level=self.level, seed=self.demo_seed, **({"demos": self.demos} if self.demos else {}))
        return out


@dataclass
class TrainConfig:
    preset: str = "quick"
    seed: int = 0
    device: str = "cpu"
    num_threads: int | None = None
    model: ModelConfig = field(default_factory=ModelConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    algorithm: AlgorithmConfig = field(default_factory=AlgorithmConfig)
    data: DataConfig = field(default_factory=DataConfig)

    def validate(self) -> None:
        """Raise UsageError at the first field that breaks its rule (module docstring)."""
        from sl3.policies import policy_names

        check_fields(self)
        a, d, m = self.algorithm, self.data, self.model
        if a.policy not in policy_names():
            raise UsageError(f"--policy {a.policy!r}: expected one of {', '.join(policy_names())}")
        if not (m.backbone in ("tiny", "minilm") or m.backbone.startswith("hf:")):
            raise UsageError(f"--backbone {m.backbone!r}: expected tiny, minilm or hf:PATH")
        if d.dev_split not in DEV_SPLITS:
            raise UsageError(f"data.dev_split {d.dev_split!r}: expected unseen or seen")
        if m.action_mode is not None and m.action_mode not in ACTION_MODES:
            raise UsageError(f"model.action_mode {m.action_mode!r}: expected compact or text")
        check_precision(self.optim.precision, self.device)
        if a.hmm not in HMM_CONFIGS:
            raise UsageError(f"--hmm {a.hmm!r}: expected one of {', '.join(HMM_CONFIGS)}")
        if a.segment_count not in SEGMENT_COUNTS:
            raise UsageError(f"--algorithm.segment_count {a.segment_count!r}: expected one of "
                             f"{', '.join(SEGMENT_COUNTS)}")
        if m.q_view_segments not in Q_VIEW_SEGMENTS:
            raise UsageError(f"--model.q_view_segments {m.q_view_segments!r}: expected one of "
                             f"{', '.join(Q_VIEW_SEGMENTS)}")
        if m.q_view_segments != "all" and not m.q_view:
            raise UsageError(f"--model.q_view_segments {m.q_view_segments}: q reads no view without "
                             "--model.q_view true")

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, d: dict[str, Any], where: str = "the training config") -> "TrainConfig":
        """The config of a saved `to_json` (or of a run directory written before the sections, or before a
        switch was retired); `where` names the file in the one line of a retired switch that was on."""
        if "variant" in d:  # a run directory written before the sections existed
            d = _from_flat(d)
        d = drop_retired(d, where)
        optim = d.get("optim")
        if isinstance(optim, dict) and "bucket_by_length" not in optim:
            # a run from before length-bucketed batches resumes with the random batches it was trained with
            d = {**d, "optim": {**optim, "bucket_by_length": False}}
        try:
            cfg = draccus.decode(cls, d)
        except Exception as exc:  # noqa: BLE001 - draccus raises several kinds; one clear line
            raise UsageError(f"not a valid training config ({exc})") from None
        return resolve(cfg)

    def save(self, path: Path) -> None:
        atomic_write_text(path, json.dumps(self.to_json(), indent=1))

    @classmethod
    def load(cls, path: Path) -> "TrainConfig":
        fix = "restore it from a copy, or train a new run with `sl3 train --out NEW_RUN`"
        data = read_json(path, "the run's config", fix)
        try:
            return cls.from_json(data, where=str(path))
        except RetiredSwitch:
            raise
        except UsageError as exc:
            raise UsageError(f"{path}: {exc}; {fix}") from None


def resolve(cfg: TrainConfig) -> TrainConfig:
    """Every None field replaced by its derived value (the rules beside the fields), validated."""
    from sl3.policies import policy_class

    cfg.validate()
    pol = policy_class(cfg.algorithm.policy)
    m, o, d = cfg.model, cfg.optim, cfg.data
    pretrained_kind = m.backbone != "tiny"
    if m.n_heads is None:
        m.n_heads = 4 if m.d_model % 4 == 0 else 1
    if m.d_ff is None:
        m.d_ff = 4 * m.d_model
    if m.action_mode is None:
        m.action_mode = "text" if pretrained_kind else "compact"
    if m.max_description_len is None:
        m.max_description_len = pol.executor_limits.max_description_len
    if m.executor_max_steps is None:
        m.executor_max_steps = pol.executor_limits.max_steps
    if o.lr is None:
        o.lr = o.pretrained_lr if pretrained_kind else o.tiny_lr
    if o.whole_demo_batch_size is None:
        o.whole_demo_batch_size = max(4, o.batch_size // pol.batch_divisor)
    if d.fraction is None:
        d.fraction = pol.default_fraction
    cfg.validate()
    return cfg


# ------------------------------------------------------------------------------------------ field rules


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

    def parse(self, text: str) -> int | float:
        """`text` (a flag's value) as this rule's kind, or ValueError saying what is wrong."""
        try:
            value: int | float = int(text) if self.kind == "int" else float(text)
        except ValueError:
            raise ValueError(f"expected {'an integer' if self.kind == 'int' else 'a number'}, got {text!r}") from None
        problem = self.check(value)
        if problem:
            raise ValueError(problem)
        return value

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
    Rule("model.max_description_len", "int", 1, optional=True),
    Rule("model.executor_max_steps", "int", 1, optional=True),
    Rule("optim.lr", "float", 0.0, optional=True, low_open=True),
    Rule("optim.tiny_lr", "float", 0.0, low_open=True),
    Rule("optim.pretrained_lr", "float", 0.0, low_open=True),
    Rule("optim.weight_decay", "float", 0.0),
    Rule("optim.batch_size", "int", 1),
    Rule("optim.whole_demo_batch_size", "int", 1, optional=True),
    Rule("optim.max_epochs", "int", 1),
    Rule("optim.refit_epochs", "int", 1, optional=True),
    Rule("optim.patience", "int", 1),
    Rule("optim.q_epochs", "int", 1),
    Rule("optim.q_init_epochs", "int", 1),
    Rule("optim.controller_epochs", "int", 1),
    Rule("optim.checkpoint_minutes", "float", 0.0),
    Rule("algorithm.iterations", "int", 1),
    Rule("data.fraction", "float", 0.01, 1.0, optional=True),
    Rule("data.dev_fraction", "float", 0.0, 1.0, high_open=True),
    Rule("data.max_demos", "int", 10, optional=True),
    Rule("data.demos", "int", 1, optional=True),
    Rule("data.demo_seed", "int", 0),
)
FIELD_RULES = {r.field: r for r in RULES}
BOOLS = ("model.pretrained", "algorithm.no_latent", "algorithm.gold_alignments", "algorithm.dp_dev",
         "algorithm.final_q_update", "model.goal_match", "model.q_view", "data.object_memory")
STRINGS = ("preset", "device", "model.backbone", "algorithm.policy", "algorithm.hmm", "algorithm.segment_count",
           "model.q_view_segments", "data.domain")


def _get(cfg: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        cfg = getattr(cfg, part)
    return cfg


def check_fields(cfg: Any) -> None:
    """Raise UsageError at the first field of `cfg` (a TrainConfig) that breaks its type or range rule."""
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
    if m.n_heads is not None and m.d_model % m.n_heads:
        raise UsageError(f"--model.n_heads={m.n_heads} must divide --model.d_model={m.d_model}")
    if cfg.data.dir is not None and (not isinstance(cfg.data.dir, str) or not cfg.data.dir.strip()):
        raise UsageError(f"--data.dir must be a directory name or null, got {cfg.data.dir!r}")


_CUDA = re.compile(r"^cuda(?::(\d+))?$")


def check_device(name: object) -> str:
    """`name` if it is a device this machine has (cpu; cuda or cuda:N when a GPU is there; mps on Apple
    silicon), else ValueError saying what exists. torch is imported only for a non-cpu name."""
    if not isinstance(name, str):
        raise ValueError(f"device must be a string such as 'cpu' or 'cuda:0', got {name!r}")
    text = name.strip()
    if text == "cpu":
        return text
    m = _CUDA.match(text)
    if m:
        import torch

        n = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if n == 0:
            raise ValueError(f"device {name!r}: no CUDA GPU on this machine; use --device cpu")
        if m.group(1) is not None and int(m.group(1)) >= n:
            raise ValueError(f"device {name!r}: this machine has {n} CUDA GPU(s) (cuda:0..cuda:{n - 1})")
        return text
    if text == "mps":
        import torch

        if not torch.backends.mps.is_available():
            raise ValueError("device 'mps': not available on this machine; use --device cpu")
        return text
    raise ValueError(f"device {name!r}: expected cpu, cuda or cuda:N (a GPU this machine has), or mps")


def require_device(cfg: Any) -> None:
    """The config's device exists here. Not part of validate: a run trained on a GPU is still read (and
    evaluated on the cpu) on a machine without one; only training on it needs the device."""
    try:
        check_device(cfg.device)
    except ValueError as exc:
        raise UsageError(f"--device: {exc}") from None


def check_precision(precision: str, device: str) -> None:
    """UsageError naming the flag when `precision` is unknown or not available on `device`: bf16 runs on CPU
    and GPU; fp16 is for CUDA only (its gradients need the scaler of `sl3.train.fit`)."""
    if precision not in PRECISIONS:
        raise UsageError(f"--optim.precision={precision!r}: expected one of {', '.join(PRECISIONS)}")
    if precision == "fp16" and not str(device).startswith("cuda"):
        raise UsageError(f"--optim.precision=fp16 needs a CUDA device (got --device {device}); "
                         "use bf16 or fp32 on the CPU")


# ------------------------------------------------------------------------------------------ retired switches

# Switches measured and dropped (docs/experiments/): field -> the value that meant "off". A config.json written
# before holds them; with that value they are dropped, anything else names the commit that still has them.
RETIRED_AT = "cf9768e"
RETIRED: dict[str, Any] = {
    "algorithm.relabel_with_plans": False,
    "algorithm.nav_recovery": 0,
    "algorithm.replayed_runs": False,
    "algorithm.label_rerank": False,
    "algorithm.label_beam": 1,
    "optim.action_balance": 0.0,
    "model.goal_attention": False,
    "model.drop_features": "",
    "algorithm.boundary_observations": False,
    "model.executor_goal": False,
    "algorithm.first_segmentation": "hmm",
    "optim.marginal_epochs": 10,
    "model.executor_context": 0,
}
# the last commit of a switch retired after RETIRED_AT (docs/experiments/: each one's finding)
RETIRED_IN: dict[str, str] = {"algorithm.boundary_observations": "eb68cee", "model.executor_goal": "fc0f5f9",
                              "algorithm.first_segmentation": "9a4ac24",
                              "optim.marginal_epochs": "9a4ac24", "model.executor_context": "e4681e3"}
# values of kept fields that were retired
RETIRED_VALUES: dict[str, tuple[Any, ...]] = {"algorithm.hmm": ("kind3",), "algorithm.segment_count": ("model_dp",)}


class RetiredSwitch(UsageError):
    """A run's config turns on a switch this version no longer has."""


def _shown(value: Any) -> str:
    return json.dumps(value) if not isinstance(value, str) else value


def drop_retired(d: dict[str, Any], where: str) -> dict[str, Any]:
    """`d` (a config's JSON) without the retired fields that hold their off value; RetiredSwitch (one line naming
    `where`, the field and the commit to check out) for one that was on."""
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in d.items()}
    for dotted, off in RETIRED.items():
        section, name = dotted.split(".")
        node = out.get(section)
        if not isinstance(node, dict) or name not in node:
            continue
        value = node.pop(name)
        if type(value) is not type(off) and not (isinstance(off, float) and type(value) is int):
            raise RetiredSwitch(_retired(where, dotted, value))
        if value != off:
            raise RetiredSwitch(_retired(where, dotted, value))
    for dotted, values in RETIRED_VALUES.items():
        section, name = dotted.split(".")
        node = out.get(section)
        if isinstance(node, dict) and isinstance(node.get(name), str) and node[name] in values:
            raise RetiredSwitch(_retired(where, dotted, node[name]))
    return out


def _retired(where: str, dotted: str, value: Any) -> str:
    commit = RETIRED_IN.get(dotted, RETIRED_AT)
    return (f"{where}: {dotted}={_shown(value)} was retired (its last version is commit {commit}); "
            f"check out {commit} to resume or evaluate this run")


# ------------------------------------------------------------------------------------------ presets, flags

# Presets: nested overrides of the defaults. One line on the command line (`--preset quick`).
PRESETS: dict[str, dict[str, Any]] = {
    # 4,000 demonstrations with the object memory and goal match: against 2,000 with them, three seeds on
    # valid_seen --limit 60, online GoTo 11.7 -> 14.7% and end to end with the planner 18.0 -> 34.5% (seed 0
    # on all of valid_seen: GoTo 8.9 -> 10.8, with the planner 16.1 -> 30.2), for about 16 min of training on
    # 2 cores instead of 11 (docs/evaluation.md, "What 4,000 demonstrations buy at the quick scale").
    # The unannotated demos' segment count from the boundary model fit to the ~370 annotated demos' alignments:
    # against the paper's count, unannotated segmentation 91.7 -> 98.5%, dev online GoTo 21.1 -> 24.1%, end to
    # end 10.3% either way, and the second DP on 370 demos instead of 3,700 (docs/experiments/
    # 2026-12-21-quick-preset-speed.md).
    "quick": {"model": {"d_model": 64, "layers": 1, "goal_match": True},
              "optim": {"tiny_lr": 3e-3, "batch_size": 32, "max_epochs": 3, "q_epochs": 1, "controller_epochs": 8},
              "algorithm": {"iterations": 2, "final_q_update": False, "dp_dev": False, "segment_count": "model"},
              "data": {"max_demos": 4000, "object_memory": True}},
    # All of train in about 2 h on 2 CPU cores (docs/training.md, "Throughput"): the width and the epochs
    # are what that budget buys; each update phase still stops early on the dev split.
    # On all of train the unannotated demos' number of segments comes from the boundary model fit to the
    # ~2,000 annotated demos' alignments (docs/training.md, "The latent loop"). The dev demos are segmented
    # as train's are (dp_dev): early stopping must score pi_E on segments like those it trains on, and with the
    # boundary model only the 159 annotated dev demos take a DP.
    # The object memory and goal match are on at this scale: one training with them lifted valid_seen's online
    # GoTo from 9.4% to 17.0% (n = 395, intervals apart) and dev's from 11.2% to 18.7% (docs/evaluation.md,
    # "Memory + goal match at the default scale").
    # pi_E's refit in the second iteration runs one epoch: on seeds 0 and 1 its first was its best (dev NLL
    # 3.332 / 3.609, then worse twice), so the same models for two epochs less, ~700 s each on one thread
    # (docs/experiments/2026-12-21-default-refit-epochs.md); at the quick scale the best refit epoch varies (1-3).
    "default": {"model": {"d_model": 64, "layers": 2, "goal_match": True},
                "optim": {"max_epochs": 4, "refit_epochs": 1, "q_epochs": 2, "controller_epochs": 4,
                          "q_init_epochs": 8},
                "algorithm": {"iterations": 2, "final_q_update": False, "segment_count": "model"},
                "data": {"max_demos": None, "object_memory": True}},
    "paper": {"model": {"backbone": "minilm"},
              "optim": {"batch_size": 16, "max_epochs": 10, "q_epochs": 8, "controller_epochs": 8},
              "algorithm": {"iterations": 3, "segment_count": "model"}, "data": {"max_demos": None}},
    "micro": {"model": {"d_model": 32, "layers": 1},
              "optim": {"tiny_lr": 3e-3, "batch_size": 16, "max_epochs": 3, "q_epochs": 3, "controller_epochs": 3,
                        "q_init_epochs": 6, "patience": 3},
              "algorithm": {"iterations": 2}, "data": {"max_demos": 48, "fraction": 0.3}},
}


def preset_names() -> tuple[str, ...]:
    """The presets' names, in the order the help lists them."""
    return tuple(PRESETS)


# The short flags of `sl3 train` are aliases of config fields (argparse dest -> field); any other field is set
# with --section.field=value (draccus), e.g. --model.d_model=64 --optim.lr=1e-4 --algorithm.dp_dev=false.
ALIASES: dict[str, str] = {
    "data": "data.dir", "fraction": "data.fraction", "max_demos": "data.max_demos", "policy": "algorithm.policy",
    "iterations": "algorithm.iterations", "hmm": "algorithm.hmm", "backbone": "model.backbone",
    "dropout": "model.dropout", "seed": "seed", "device": "device",
}
# on/off flags: argparse dest -> (field, the value the flag sets)
SWITCHES: dict[str, tuple[str, bool]] = {
    "no_pretrain": ("model.pretrained", False), "no_latent": ("algorithm.no_latent", True),
    "gold_alignments": ("algorithm.gold_alignments", True),
}


def parse_config(preset: str, args: list[str]) -> TrainConfig:
    """The preset's config with `--section.field=value` overrides applied (draccus), resolved."""
    if preset not in PRESETS:
        raise UsageError(f"--preset {preset!r}: expected one of {', '.join(PRESETS)}")
    base = {"preset": preset, **PRESETS[preset]}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{preset}.json"
        atomic_write_text(path, json.dumps(base))
        try:
            cfg = draccus.parse(TrainConfig, config_path=path, args=args, exit_on_error=False)
        except draccus.utils.DraccusException as exc:  # its messages for union types span several lines
            raise UsageError(f"sl3 train: {' '.join(str(exc).split())}") from None
        except Exception as exc:  # noqa: BLE001 - draccus lets YAML and type errors of a flag's value through
            flag = next((a for a in args if not _plain(a)), args[-1] if args else "")
            raise UsageError(f"sl3 train: cannot parse {flag!r} ({type(exc).__name__}: "
                             f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    cfg = resolve(cfg)
    require_device(cfg)  # a new run from flags trains here: its device must exist
    return cfg


def preset_config(name: str, overrides: dict[str, Any] | None = None,
                  extra_args: list[str] | None = None) -> TrainConfig:
    """The preset `name` with `overrides` ({"section.field": value}, None values ignored) and then
    `extra_args` (`--section.field=value` flags) applied, resolved."""
    args = [f"--{k}={_flag_value(v)}" for k, v in (overrides or {}).items() if v is not None]
    return parse_config(name, args + list(extra_args or []))


def with_defaults(flags: Sequence[str], groups: Sequence[Sequence[str]]) -> list[str]:
    """`flags` (`--section.field=value`) after each group of default flags none of whose fields `flags` sets:
    a group is taken whole or not at all, so that defaults that only make sense together stay together."""
    given = {f.split("=", 1)[0] for f in flags}
    out = [d for g in groups if not any(d.split("=", 1)[0] in given for d in g) for d in g]
    return [*out, *flags]


def epochs_overrides(epochs: int | None) -> dict[str, Any]:
    """`--epochs N`: the max epochs of every model in every update phase (pi_E, its refits, q, pi_C)."""
    if epochs is None:
        return {}
    return {"optim.max_epochs": epochs, "optim.refit_epochs": epochs, "optim.q_epochs": epochs,
            "optim.controller_epochs": epochs}


def _plain(arg: str) -> bool:
    """A flag whose value is printable text (draccus's YAML reader refuses control characters)."""
    return arg.isprintable()


def _flag_value(v: Any) -> str:
    return json.dumps(v) if isinstance(v, bool) else str(v)


# The flat keys of configs written before the sections existed, and where they live now.
FLAT_KEYS: dict[str, str] = {
    "variant": "algorithm.policy", "domain": "data.domain", "data": "data.dir", "fraction": "data.fraction",
    "dev_fraction": "data.dev_fraction", "max_demos": "data.max_demos", "backbone": "model.backbone",
    "pretrained": "model.pretrained", "d_model": "model.d_model", "layers": "model.layers",
    "dropout": "model.dropout", "action_mode": "model.action_mode", "max_segment_len": "model.max_segment_len",
    "lr": "optim.lr", "weight_decay": "optim.weight_decay", "batch_size": "optim.batch_size",
    "max_epochs": "optim.max_epochs", "patience": "optim.patience", "q_epochs": "optim.q_epochs",
    "q_init_epochs": "optim.q_init_epochs", "controller_epochs": "optim.controller_epochs",
    "iterations": "algorithm.iterations", "no_latent": "algorithm.no_latent",
    "gold_alignments": "algorithm.gold_alignments", "hmm_config": "algorithm.hmm",
    "relabel_with_plans": "algorithm.relabel_with_plans", "dp_dev": "algorithm.dp_dev",
    "final_q_update": "algorithm.final_q_update",
    "preset": "preset", "seed": "seed", "device": "device", "num_threads": "num_threads",
}


def _from_flat(flat: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in flat.items():
        if key not in FLAT_KEYS:
            raise UsageError(f"unknown training config key {key!r}")
        *sections, name = FLAT_KEYS[key].split(".")
        node = out
        for s in sections:
            node = node.setdefault(s, {})
        node[name] = value
    return out
