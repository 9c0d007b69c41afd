"""What a training run works on: its demonstrations and split (RunData) and its policy's fresh models."""

from __future__ import annotations

import logging
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from sl3.interface import Demonstration, Domain, ObservationSource
from sl3.errors import UsageError
from sl3.policies import Policy
from sl3.segmentation.io import DataSource, SegmentationsHeader
from sl3.train.config import TrainConfig
from sl3.train.manifest import Manifest, check_manifest, make_manifest

log = logging.getLogger(__name__)

TRAIN_SPLIT = "train"  # the one split a run's demonstrations (train and dev groups alike) come from


def subset_demos(demos: Sequence[Demonstration], max_demos: int | None, seed: int) -> list[Demonstration]:
    """A seeded subset of whole episodes (all their annotations), `max_demos` demonstrations in all."""
    if max_demos is None or max_demos >= len(demos):
        return list(demos)
    by_episode: dict[str, list[Demonstration]] = {}
    for d in demos:
        by_episode.setdefault(d.episode_id, []).append(d)
    order = sorted(by_episode)
    random.Random(seed).shuffle(order)
    out: list[Demonstration] = []
    for eid in order:
        out.extend(by_episode[eid])
        if len(out) >= max_demos:
            break
    return sorted(out[:max_demos], key=lambda d: d.demo_id)


@dataclass
class RunData:
    config: TrainConfig
    domain: Domain
    manifest: Manifest
    train_demos: list[Demonstration]
    dev_demos: list[Demonstration]
    annotated_ids: frozenset[str]
    store: ObservationSource
    split: str = TRAIN_SPLIT
    source: DataSource | None = None  # where the domain read the split, when it says (`Domain.data_source`)

    @property
    def all_demos(self) -> list[Demonstration]:
        return self.train_demos + self.dev_demos

    @property
    def segmentations_header(self) -> SegmentationsHeader:
        """The header of the run's segmentations files: their demonstrations' split and its data."""
        return SegmentationsHeader(self.split, self.source)


def data_source(domain: Domain, split: str) -> DataSource | None:
    """The domain's `data_source(split)` (optional in the protocol) as a DataSource; None without one."""
    fn = getattr(domain, "data_source", None)
    if not callable(fn):
        return None
    d = fn(split)
    return DataSource(path=str(d["path"]), id=str(d["id"]))


def prepare_data(cfg: TrainConfig, run_dir: Path, domain: Domain, obs_cache: Path | None = None,
                 world: Any = None) -> RunData:
    """Load the domain's train split, take the configured subset, make (or reload) the split manifest, build
    the observations; the split's data source is read once here for the segmentations files' header.

    Under torchrun, rank 0 writes the manifest and the observation cache; the other ranks wait and read them.
    """
    from sl3.train.distributed import World, barrier

    world = world or World()
    demos = subset_demos(domain.demonstrations(TRAIN_SPLIT), cfg.data.max_demos, cfg.seed)
    mpath = run_dir / "manifest.json"
    if world.is_main and not mpath.exists():
        make_manifest(demos, cfg.data.fraction, cfg.seed, cfg.data.dev_fraction, cfg.data.dev_split).save(mpath)
    barrier(world)
    manifest = Manifest.load(mpath)
    check_manifest(manifest, demos)
    by_id = {d.demo_id: d for d in demos}
    train = [by_id[i] for i in manifest.annotated + manifest.unannotated]
    train.sort(key=lambda d: d.demo_id)
    dev = [by_id[i] for i in manifest.dev]
    # The dev groups get annotations at the same fraction as train, so early stopping sees the same
    # kind of data as training and no extra annotation is spent.
    dev_order = sorted(i for i in manifest.dev if by_id[i].descriptions)
    random.Random(cfg.seed + 1).shuffle(dev_order)
    dev_ann = set(dev_order[: max(1, round(cfg.data.fraction * len(dev_order)))]) if dev_order else set()
    annotated = frozenset(manifest.annotated) | frozenset(dev_ann)
    cache = obs_cache or run_dir / "observations.npz"
    if world.is_main:
        domain.observations(demos, cache)
    barrier(world)
    store = domain.observations(demos, cache)
    log.info("run data: %d train demos (%d annotated), %d dev demos (%d annotated) from %d episodes",
             len(train), len(manifest.annotated), len(dev), len(dev_ann), len({d.episode_id for d in demos}))
    return RunData(cfg, domain, manifest, train, dev, annotated, store, TRAIN_SPLIT, data_source(domain, TRAIN_SPLIT))


def backbone_config(cfg: TrainConfig):  # noqa: ANN201
    from sl3.models.config import BackboneConfig

    m = cfg.model
    return BackboneConfig(kind=m.backbone, pretrained=m.pretrained, d_model=m.d_model, n_heads=m.n_heads,
                          n_encoder_layers=m.layers, n_decoder_layers=m.layers, d_ff=m.d_ff, dropout=m.dropout)


def build_policy(data: RunData, policy_cls: type[Policy]) -> Policy:
    """Fresh models of the policy; a tiny backbone's word vocabulary comes from train's goals and annotated
    descriptions (or the policy's own executor texts)."""
    from sl3.models.config import ControllerConfig, ExecutorConfig, ProposalConfig
    from sl3.models.controller import Controller
    from sl3.models.executor import Executor
    from sl3.models.proposal import Proposal

    cfg = data.config
    torch_seed(cfg.seed)
    demos = data.train_demos
    language = data.domain.language
    goals = [d.goal for d in demos]
    descs = [t for d in demos if d.demo_id in data.annotated_ids for t in d.descriptions]
    specs = sorted({s for d in demos for s in d.actions}, key=lambda s: (s.action, s.object_class or "",
                                                                         s.receptacle_class or ""))
    bb = backbone_config(cfg)
    which = policy_cls.model_names
    models: dict[str, Any] = {}
    if "controller" in which:
        models["controller"] = Controller(ControllerConfig(backbone=bb), texts=goals + descs, goals=goals)
    if "executor" in which:
        spec = data.domain.observation_spec
        m = cfg.model
        ecfg = ExecutorConfig(backbone=bb, action_mode=m.action_mode, obs_dim=spec.obs_dim,
                              state_dim=spec.state_dim, max_segment_len=m.max_segment_len,
                              max_description_len=m.max_description_len, max_steps=m.executor_max_steps,
                              goal_match=m.goal_match)
        texts = policy_cls().executor_texts(demos, data.annotated_ids)
        models["executor"] = Executor(ecfg, texts=texts if texts is not None else descs, specs=specs,
                                      language=language)
    if "proposal" in which:
        if cfg.model.q_view and not data.domain.observation_spec.row_words:
            raise UsageError(f"--model.q_view: the {data.domain.name} domain's ObservationSpec names no objects "
                             "(row_words), so q cannot read what the agent sees")
        models["proposal"] = Proposal(ProposalConfig(backbone=bb, view=cfg.model.q_view), texts=goals + descs,
                                      specs=specs, language=language)
    return policy_cls(**models)


def torch_seed(seed: int) -> None:
    import torch

    torch.manual_seed(seed)
