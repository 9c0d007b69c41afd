"""What the run-reading benchmarks share: a trained run, its latest (or a named) segmentation, and a seeded
sample of its unannotated train demos that the segmentation covers."""

from __future__ import annotations

import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass
class RunSample:
    config: Any
    domain: Any
    data: Any  # sl3.train.setup.RunData
    policy: Any
    segmentation: Path
    segs: dict[str, Any]  # demo_id -> Segmentation
    demos: list[Any]  # the sample of unannotated train demos


def load_run_sample(run: str | Path, n_demos: int, segmentation: str | None = None, seed: int = 0) -> RunSample:
    from sl3.policies import policy_class
    from sl3.segment.io import read_segmentations
    from sl3.train.run import run_domain
    from sl3.train.run_files import load_config
    from sl3.train.setup import prepare_data

    run = Path(run)
    cfg = load_config(run)
    domain = run_domain(cfg)
    data = prepare_data(cfg, run, domain)
    policy = policy_class(cfg.algorithm.policy).load(run, domain.language)
    segdir = run / "segmentations"
    path = segdir / segmentation if segmentation else max(segdir.glob("it*.jsonl"), key=lambda p: p.stat().st_mtime)
    segs = {s.demo_id: s for s in read_segmentations(path)}
    pool = [x for x in data.train_demos if x.demo_id not in data.annotated_ids and x.demo_id in segs]
    demos = random.Random(seed).sample(pool, min(n_demos, len(pool)))
    return RunSample(cfg, domain, data, policy, path, segs, demos)
