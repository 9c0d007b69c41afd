"""One entry point for every variant: `train(config, run_dir)` and `resume(run_dir)`."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import torch

from sl3.errors import UsageError
from sl3.train.checkpoint import MetricsLog, RunState
from sl3.train.config import TrainConfig
from sl3.train.distributed import World, barrier, init_world
from sl3.train.setup import MODEL_NAMES, build_models, load_models, prepare_data


def models_for(cfg: TrainConfig) -> tuple[str, ...]:
    if cfg.variant == "seq2seq":
        return ("executor",)
    if cfg.variant == "seq2seq2seq":
        return ("controller", "executor")
    return MODEL_NAMES


def train(cfg: TrainConfig, run_dir: Path, resume: bool = False, stop_after: str | None = None,
          obs_cache: Path | None = None, world: World | None = None) -> Path:
    """Train (or continue) the run in `run_dir`. Returns run_dir."""
    cfg.validate()
    world = world or init_world(cfg.device)
    run_dir = Path(run_dir)
    # Two processes on two cores each wanting two threads thrash (measured 8x slower): one thread a rank.
    threads = cfg.num_threads or (1 if world.active else None)
    if threads:
        torch.set_num_threads(threads)
    cpath = run_dir / "config.json"
    if resume:
        if not cpath.exists():
            raise UsageError(f"--resume {run_dir}: no config.json there (not a run directory)")
        saved = TrainConfig.load(cpath)
        if saved.to_json() != cfg.to_json():
            raise UsageError(f"--resume {run_dir}: the given config differs from the run's config.json")
    elif cpath.exists() and RunState.load(run_dir).done:
        raise UsageError(f"{run_dir} already holds a run; use `sl3 train --resume {run_dir}` or another --out")
    if world.is_main:
        run_dir.mkdir(parents=True, exist_ok=True)
        cfg.save(cpath)
    barrier(world)
    state = RunState.load(run_dir)
    log = MetricsLog(run_dir / "metrics.jsonl", enabled=world.is_main)
    t0 = time.time()
    data = prepare_data(cfg, run_dir, obs_cache, world)
    which = models_for(cfg)
    if state.done and all((run_dir / "models" / n).exists() for n in which):
        models = load_models(run_dir, which)
    else:
        texts = None
        if cfg.variant == "seq2seq":
            texts = [d.goal for d in data.train_demos]
        elif cfg.variant == "seq2seq2seq":
            from sl3.train.baselines import join_plan

            texts = [join_plan(d.descriptions) for d in data.train_demos if d.demo_id in data.annotated_ids]
        models = build_models(data, which, executor_texts=texts)
    for _, m in models.items():
        m.to(cfg.device)
    log.log(phase="setup", event="start", resumed=bool(state.done), done=list(state.done), world=world.size)
    if cfg.variant == "sl3":
        from sl3.train.sl3 import SL3Trainer

        SL3Trainer(data, models, run_dir, world, log).run(state, stop_after)
    else:
        from sl3.train.baselines import BaselineTrainer

        BaselineTrainer(data, models, run_dir, world, log).run(state, stop_after)
    log.log(phase="end", event="done", wall_s=round(time.time() - t0, 1))
    if world.is_main:
        print(f"run complete: {run_dir} ({time.time() - t0:.0f} s)", file=sys.stderr)
    return run_dir


def resume(run_dir: Path, stop_after: str | None = None, obs_cache: Path | None = None) -> Path:
    cfg = TrainConfig.load(Path(run_dir) / "config.json")
    return train(cfg, run_dir, resume=True, stop_after=stop_after, obs_cache=obs_cache)
