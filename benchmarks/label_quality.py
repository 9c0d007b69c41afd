"""q's label quality on a trained run's unannotated train demos, three ways: greedy (the paper's argmax),
beam search, and beam candidates reranked by log q + log pi_E (`sl3.train.labelling`), each against the
held-back human descriptions (`sl3.train.label_quality`). Inference only: nothing is trained.

    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/label_quality.py --run RUN [--demos 500] [--beam 4]
        [--segmentation it2.segment.jsonl]

Uses the run's latest segmentation (or the one named) for the segments, so every way labels the same
segments; the demos are a seeded sample of the run's unannotated train demos.
"""

from __future__ import annotations

import argparse
import json
import random
import time
from pathlib import Path

import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", required=True)
    ap.add_argument("--demos", type=int, default=500)
    ap.add_argument("--beam", type=int, default=4)
    ap.add_argument("--segmentation", default=None, help="file under RUN/segmentations (default: the latest)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from sl3.policies import policy_class
    from sl3.segment.io import read_segmentations
    from sl3.train.examples import proposal_inputs, relabel
    from sl3.train.label_quality import label_quality
    from sl3.train.labelling import label_segments
    from sl3.train.run import run_domain
    from sl3.train.run_files import load_config
    from sl3.train.setup import prepare_data

    run = Path(args.run)
    cfg = load_config(run)
    domain = run_domain(cfg)
    data = prepare_data(cfg, run, domain)
    policy = policy_class(cfg.algorithm.policy).load(run, domain.language)
    segdir = run / "segmentations"
    path = segdir / args.segmentation if args.segmentation else max(segdir.glob("*.jsonl"), key=lambda p: p.stat().st_mtime)
    segs = {s.demo_id: s for s in read_segmentations(path)}
    pool = [x for x in data.train_demos if x.demo_id not in data.annotated_ids and x.demo_id in segs]
    demos = random.Random(args.seed).sample(pool, min(args.demos, len(pool)))
    items, where = [], []
    for i, x in enumerate(demos):
        s = segs[x.demo_id]
        for j, ((g, seg, nxt), (start, _)) in enumerate(zip(proposal_inputs(x, s), s.segments())):
            items.append((g, seg, nxt, x.episode_id, start))
            where.append((i, j))
    policy.proposal.eval()
    policy.executor.eval()
    skill_of = getattr(domain, "skill_of", None)
    rows = {}
    for name, beam, ex in (("greedy", 1, None), (f"beam {args.beam}", args.beam, None),
                           (f"beam {args.beam} + pi_E rerank", args.beam, policy.executor)):
        torch.manual_seed(0)
        t0 = time.perf_counter()
        texts = label_segments(policy.proposal, items, 64, beam, ex, data.store, desc=name)
        wall = time.perf_counter() - t0
        labels = [[""] * segs[x.demo_id].num_segments for x in demos]
        for (i, j), t in zip(where, texts):
            labels[i][j] = t
        relabelled = {x.demo_id: relabel(segs[x.demo_id], lab) for x, lab in zip(demos, labels)}
        rows[name] = {**label_quality(demos, relabelled, skill_of), "seconds": round(wall, 1)}
    print(json.dumps({"run": str(run), "segmentation": path.name, "demos": len(demos), "segments": len(items),
                      "ways": rows}, indent=1))


if __name__ == "__main__":
    main()
