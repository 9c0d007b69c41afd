"""What the next DP iteration would do to a trained run's segmentation, on a sample of its unannotated
train demos, without training anything: each demo is aligned (Algorithm 2) to its current labels under
the run's executor, and the segmentation accuracy against gold is printed before and after, on the same
demos, with how many demos changed for better or worse.

    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/dp_iteration.py --run RUN [--demos 1000]
        [--segmentation it1.jsonl]

A quick check of whether the latent loop pays off at a run's scale (issue 14 part 4) before paying for the
whole segment phase.
"""

from __future__ import annotations

import argparse
import json
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", required=True)
    ap.add_argument("--demos", type=int, default=1000)
    ap.add_argument("--segmentation", default=None, help="file under RUN/segmentations (default: the latest)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from tqdm.auto import tqdm

    from sl3.segment.metrics import segmentation_metrics
    from sl3.train.align import dp_align
    from trained_run import load_run_sample

    r = load_run_sample(args.run, args.demos, args.segmentation, args.seed)
    cfg, data, segs, demos, path = r.config, r.data, r.segs, r.demos, r.segmentation
    ex = r.policy.executor.eval()

    def acc(bounds, d) -> float:
        return segmentation_metrics([bounds], [d.gold_boundaries], [len(d.actions)])["accuracy"]

    t0 = time.perf_counter()
    before, after, better, worse, counts_right = [], [], 0, 0, 0
    for d in tqdm(demos, desc="DP", unit="demo"):
        old = segs[d.demo_id]
        _, bounds = dp_align(ex, d, list(old.labels or ()), data.store.demo(d.episode_id), cfg.model.max_segment_len)
        new = old.boundaries if bounds is None else bounds
        a, b = acc(old.boundaries, d), acc(new, d)
        before.append(a)
        after.append(b)
        better += b > a
        worse += b < a
        counts_right += len(old.boundaries) == len(d.gold_boundaries)
    n_act = [len(d.actions) for d in demos]
    w = lambda xs: sum(x * n for x, n in zip(xs, n_act)) / sum(n_act)  # noqa: E731 - action-weighted, as the runs log
    print(json.dumps({"run": args.run, "segmentation": path.name, "demos": len(demos),
                      "accuracy_before": round(w(before), 4), "accuracy_after_dp": round(w(after), 4),
                      "demos_better": better, "demos_worse": worse, "demos_unchanged": len(demos) - better - worse,
                      "segment_count_right": counts_right, "seconds": round(time.perf_counter() - t0, 1)}, indent=1))


if __name__ == "__main__":
    main()
