"""Baum-Welch restarts of a run's first segmentation (issue 14: why quick seeds differ): for each restart
seed, the HMM's log-likelihood on the run's train demos, the share of its annotated demos the free
segmentation cuts into exactly their K segments (what `HMMSegmenter.fit` chooses by, with the likelihood),
and, to judge the choice only, accuracy and segment-count error on the unannotated demos against gold.

usage: python benchmarks/hmm_restarts.py --run RUN [--seeds 0-5] [--data DIR]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from sl3.alfred.paths import resolve_data_dir
from sl3.domain.registry import make as make_domain
from sl3.segment.hmm import ActionKinds, HMMSegmenter, choose_restart
from sl3.segment.metrics import segmentation_metrics
from sl3.train.run_files import load_config
from sl3.train.initial import hmm_config
from sl3.train.manifest import Manifest


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True)
    ap.add_argument("--seeds", default="0-5", help="restart seeds, FIRST-LAST")
    ap.add_argument("--data", default=None)
    args = ap.parse_args()
    first, last = (int(x) for x in args.seeds.split("-"))
    cfg = load_config(Path(args.run))
    m = Manifest.load(f"{args.run}/manifest.json")
    domain = make_domain(cfg.data.domain, **cfg.data.domain_settings(str(resolve_data_dir(args.data))))
    demos = {d.demo_id: d for d in domain.demonstrations("train")}
    ann, un = [demos[i] for i in m.annotated], [demos[i] for i in m.unannotated]
    seen: dict[str, list[str]] = {}
    for d in ann + un:
        seen.setdefault(d.episode_id, [a.action for a in d.actions])
    counts = [([a.action for a in d.actions], len(d.descriptions)) for d in ann]
    kinds = ActionKinds.of(domain.language)
    base = hmm_config(cfg.algorithm.hmm, cfg.seed)
    print(f"run {args.run}: {len(seen)} episodes fit, {len(ann)} annotated, {len(un)} unannotated demos; "
          f"the run's restarts are seeds {base.seed}..{base.seed + base.n_init - 1}")
    print(f"{'seed':>4s} {'log-lik':>10s} {'K agree':>8s} {'unann. acc':>11s} {'count err':>10s} {'s':>4s}")
    lls, agree = [], []
    for s in range(first, last + 1):
        t = time.time()
        seg = HMMSegmenter(dataclasses.replace(base, seed=s, n_init=1), kinds=kinds).fit(list(seen.values()), counts)
        r = seg.restarts[0]
        met = segmentation_metrics(seg.segment_many([[a.action for a in d.actions] for d in un]),
                                   [list(d.gold_boundaries) for d in un], [len(d.actions) for d in un])
        lls.append(r["log_likelihood"])
        agree.append(r["count_agreement"])
        print(f"{s:4d} {r['log_likelihood']:10.1f} {r['count_agreement']:8.3f} {met['accuracy']:11.3f} "
              f"{met['segment_count_error']:10.3f} {time.time() - t:4.0f}")
    run_idx = [s - first for s in range(base.seed, base.seed + base.n_init) if first <= s <= last]
    if len(run_idx) == base.n_init:
        by_ll = max(run_idx, key=lambda i: lls[i])
        chosen = run_idx[choose_restart([lls[i] for i in run_idx], [agree[i] for i in run_idx], base.count_tolerance)]
        print(f"the run's restarts: likelihood alone keeps seed {first + by_ll}; with the annotated counts, "
              f"seed {first + chosen}")


if __name__ == "__main__":
    main()
