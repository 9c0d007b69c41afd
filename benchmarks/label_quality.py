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
import time

import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", required=True)
    ap.add_argument("--demos", type=int, default=500)
    ap.add_argument("--beam", type=int, default=4)
    ap.add_argument("--segmentation", default=None, help="file under RUN/segmentations (default: the latest)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from sl3.train.examples import q_views, relabel
    from sl3.train.label_quality import label_quality
    from sl3.train.labelling import label_segments, per_demo, segment_items
    from trained_run import load_run_sample

    r = load_run_sample(args.run, args.demos, args.segmentation, args.seed)
    policy, domain, data, segs, demos, path, run = r.policy, r.domain, r.data, r.segs, r.demos, r.segmentation, args.run
    views = q_views(r.config.model, data.store, domain)
    items, where = segment_items(demos, segs, views)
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
        labels = per_demo(demos, segs, where, texts)
        relabelled = {x.demo_id: relabel(segs[x.demo_id], lab) for x, lab in zip(demos, labels)}
        rows[name] = {**label_quality(demos, relabelled, skill_of), "seconds": round(wall, 1)}
    print(json.dumps({"run": run, "segmentation": path.name, "demos": len(demos), "segments": len(items),
                      "ways": rows}, indent=1))


if __name__ == "__main__":
    main()
