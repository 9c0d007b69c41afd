"""What a training run works on: its demonstrations and split (RunData) and its three models (RunModels)."""

from __future__ import annotations

import random
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from sl3.alfred.data import load_split
from sl3.alfred.demos import Demonstration, Manifest, build_demonstrations, check_manifest, make_manifest
from sl3.alfred.paths import resolve_data_dir
from sl3.train.checkpoint import atomic_save_dir
from sl3.train.config import TrainConfig
from sl3.train.examples import demo_specs
from sl3.train.observations import ObservationStore, build_store

MODEL_NAMES = ("controller", "executor", "proposal")


def subset_demos(demos: Sequence[Demonstration], max_demos: int | None, seed: int) -> list[Demonstration]:
    """A seeded subset of whole trajectories (all their annotations), `max_demos` demonstrations in all."""
    if max_demos is None or max_demos >= len(demos):
        return list(demos)
    by_traj: dict[str, list[Demonstration]] = {}
    for d in demos:
        by_traj.setdefault(d.trajectory.task_id, []).append(d)
    order = sorted(by_traj)
    random.Random(seed).shuffle(order)
    out: list[Demonstration] = []
    for tid in order:
        out.extend(by_traj[tid])
        if len(out) >= max_demos:
            break
    return sorted(out[:max_demos], key=lambda d: d.demo_id)


@dataclass
class RunData:
    config: TrainConfig
    data_dir: Path
    manifest: Manifest
    train_demos: list[Demonstration]
    dev_demos: list[Demonstration]
    annotated_ids: frozenset[str]
    store: ObservationStore

    @property
    def all_demos(self) -> list[Demonstration]:
        return self.train_demos + self.dev_demos


def prepare_data(cfg: TrainConfig, run_dir: Path, obs_cache: Path | None = None, world: Any = None) -> RunData:
    """Load train, take the configured subset, make (or reload) the split manifest, replay observations.

    Under torchrun, rank 0 writes the manifest and the observation cache; the other ranks wait and read them.
    """
    from sl3.train.distributed import World, barrier

    world = world or World()
    data_dir = resolve_data_dir(cfg.data)
    result = load_split(data_dir, "train", verbose=False)
    demos = subset_demos(build_demonstrations(result.trajectories), cfg.max_demos, cfg.seed)
    mpath = run_dir / "manifest.json"
    if world.is_main and not mpath.exists():
        make_manifest(demos, cfg.fraction, cfg.seed, cfg.dev_fraction).save(mpath)
    barrier(world)
    manifest = Manifest.load(mpath)
    check_manifest(manifest, demos)
    by_id = {d.demo_id: d for d in demos}
    train = [by_id[i] for i in manifest.annotated + manifest.unannotated]
    train.sort(key=lambda d: d.demo_id)
    dev = [by_id[i] for i in manifest.dev]
    # The dev floor plans get annotations at the same fraction as train, so early stopping sees the same
    # kind of data as training and no extra annotation is spent.
    dev_order = sorted(i for i in manifest.dev)
    random.Random(cfg.seed + 1).shuffle(dev_order)
    dev_ann = set(dev_order[: max(1, round(cfg.fraction * len(dev_order)))]) if dev_order else set()
    annotated = frozenset(manifest.annotated) | frozenset(dev_ann)
    trajs = {d.trajectory.task_id: d.trajectory for d in demos}
    cache = obs_cache or run_dir / "observations.npz"
    if world.is_main:
        build_store(list(trajs.values()), data_dir, cache)
    barrier(world)
    store = build_store(list(trajs.values()), data_dir, cache)
    if world.is_main:
        print(f"run data: {len(train)} train demos ({len(manifest.annotated)} annotated), {len(dev)} dev demos "
              f"({len(dev_ann)} annotated) from {len(trajs)} trajectories", file=sys.stderr)
    return RunData(cfg, data_dir, manifest, train, dev, annotated, store)


@dataclass
class RunModels:
    controller: Any = None
    executor: Any = None
    proposal: Any = None
    kinds: dict[str, str] = field(default_factory=dict)

    def items(self) -> list[tuple[str, Any]]:
        return [(n, getattr(self, n)) for n in MODEL_NAMES if getattr(self, n) is not None]


def backbone_config(cfg: TrainConfig):  # noqa: ANN201
    from sl3.models.config import BackboneConfig

    return BackboneConfig(kind=cfg.backbone, pretrained=cfg.pretrained, d_model=cfg.d_model,
                          n_heads=4 if cfg.d_model % 4 == 0 else 1, n_encoder_layers=cfg.layers,
                          n_decoder_layers=cfg.layers, d_ff=4 * cfg.d_model, dropout=cfg.dropout)


def build_models(data: RunData, which: Sequence[str] = MODEL_NAMES, executor_texts: Sequence[str] | None = None
                 ) -> RunModels:
    """Fresh models; a tiny backbone's word vocabulary comes from train's goals and annotated descriptions."""
    from sl3.models.config import ControllerConfig, ExecutorConfig, ProposalConfig
    from sl3.models.controller import Controller
    from sl3.models.executor import Executor
    from sl3.models.proposal import Proposal

    cfg = data.config
    torch_seed(cfg.seed)
    demos = data.train_demos
    goals = [d.goal for d in demos]
    descs = [t for d in demos if d.demo_id in data.annotated_ids for t in d.descriptions]
    specs = sorted({s for d in demos for s in demo_specs(d)}, key=lambda s: (s.action, s.object_class or "",
                                                                              s.receptacle_class or ""))
    bb = backbone_config(cfg)
    models = RunModels()
    if "controller" in which:
        models.controller = Controller(ControllerConfig(backbone=bb), texts=goals + descs)
    if "executor" in which:
        from sl3.sim.observation import OBJECT_FEATURES, STATE_FEATURES

        ecfg = ExecutorConfig(backbone=bb, action_mode=cfg.action_mode, obs_dim=_width(OBJECT_FEATURES),
                              state_dim=_width(STATE_FEATURES), max_segment_len=cfg.max_segment_len,
                              max_description_len=128 if cfg.variant != "sl3" else 64,
                              max_steps=300 if cfg.variant != "sl3" else 100)
        texts = list(executor_texts) if executor_texts is not None else descs
        models.executor = Executor(ecfg, texts=texts, specs=specs)
    if "proposal" in which:
        models.proposal = Proposal(ProposalConfig(backbone=bb), texts=goals + descs, specs=specs)
    return models


def _width(x: Any) -> int:
    return int(x) if isinstance(x, int) else len(x)


def torch_seed(seed: int) -> None:
    import torch

    torch.manual_seed(seed)


def save_models(models: RunModels, run_dir: Path) -> None:
    for name, model in models.items():
        atomic_save_dir(run_dir / "models" / name, model.save_pretrained)


def load_models(run_dir: Path, which: Sequence[str] = MODEL_NAMES) -> RunModels:
    from sl3.models.controller import Controller
    from sl3.models.executor import Executor
    from sl3.models.proposal import Proposal

    classes = {"controller": Controller, "executor": Executor, "proposal": Proposal}
    models = RunModels()
    for name in which:
        d = Path(run_dir) / "models" / name
        if d.exists():
            setattr(models, name, classes[name].from_pretrained(d))
    return models
