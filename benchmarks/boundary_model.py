"""Does a boundary model learnt from the annotated demos' alignments segment the unannotated ones better
than the HMM count the DP keeps? (issue 14 part 4; `sl3.segment.boundary_model`)

    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/boundary_model.py --run RUN [--demos 1000]
        [--segmentation it2.segment.jsonl] [--compare it1.segment.jsonl] [--align-annotated] [--dp]

The model is fit to the annotated train demos' segmentation in the run's file (with --align-annotated:
re-aligned first under the run's pi_E to their descriptions, as the next DP phase would; a DP phase's own
file, e.g. it2.segment.jsonl, already holds those alignments). It is scored against gold on a sample of
unannotated train demos (split by whether another annotation of the same trajectory is annotated, since
those share its actions; --demos 0: all of them) and on the dev demos (floor plans unseen in training),
beside the file's segmentation of the same demos and those of the --compare files. "hybrid" is the file's
segmentation where the model's count equals the file's, else the model's: on a DP phase's file that is
exactly what `--algorithm.segment_count=model_dp` computes. With --dp the DP to q's labels is recomputed
here (for a file of a label phase, e.g. it1.jsonl).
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
    ap.add_argument("--compare", action="append", default=[], help="another file under RUN/segmentations")
    ap.add_argument("--align-annotated", action="store_true")
    ap.add_argument("--dp", action="store_true")
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from tqdm.auto import tqdm

    from sl3.segment.boundary_model import BoundarySettings, fit_boundary_model
    from sl3.segment.metrics import segmentation_metrics
    from sl3.train.align import dp_align
    from trained_run import load_run_sample

    r = load_run_sample(args.run, args.demos or 10**9, args.segmentation, args.seed)
    cfg, data, segs = r.config, r.data, r.segs
    ex = r.policy.executor.eval()
    t0 = time.perf_counter()
    ann = [x for x in data.train_demos if x.demo_id in data.annotated_ids and x.demo_id in segs]
    ann_bounds = []
    for d in tqdm(ann, desc="annotated", unit="demo", disable=not args.align_annotated):
        b = segs[d.demo_id].boundaries
        if args.align_annotated:
            _, new = dp_align(ex, d, list(d.descriptions), data.store.demo(d.episode_id), cfg.model.max_segment_len)
            b = b if new is None else new
        ann_bounds.append(b)
    t_align = time.perf_counter() - t0
    model, losses = fit_boundary_model([d.actions for d in ann], ann_bounds,
                                       BoundarySettings(epochs=args.epochs, seed=args.seed))
    t_fit = time.perf_counter() - t0 - t_align

    def score(demos, bounds):
        m = segmentation_metrics(bounds, [d.gold_boundaries for d in demos], [len(d.actions) for d in demos])
        return {"accuracy": round(m["accuracy"], 4), "boundary_f1": round(m["boundary_f1"], 4),
                "segment_count_error": round(m["segment_count_error"], 4), "demos": m["n_demos"]}

    from sl3.segment.io import read_segmentations

    compare = {f: {s.demo_id: s for s in read_segmentations(args.run + "/segmentations/" + f)} for f in args.compare}
    annotated_episodes = {d.episode_id for d in ann}
    groups = {
        "unannotated, trajectory not annotated": [d for d in r.demos if d.episode_id not in annotated_episodes],
        "unannotated, another annotation annotated": [d for d in r.demos if d.episode_id in annotated_episodes],
        "dev (unseen floor plans)": [d for d in data.dev_demos if d.demo_id in segs],
    }
    out: dict = {"run": args.run, "segmentation": r.segmentation.name, "annotated_fit_on": len(ann),
                 "align_annotated": args.align_annotated, "epoch_losses": [round(x, 4) for x in losses],
                 "seconds_align": round(t_align, 1), "seconds_fit": round(t_fit, 1)}
    for name, demos in groups.items():
        if not demos:
            continue
        pred = model.boundaries([d.actions for d in demos])
        row = {name_: score(demos, [other[d.demo_id].boundaries for d in demos]) for name_, other in compare.items()}
        row[r.segmentation.name] = score(demos, [segs[d.demo_id].boundaries for d in demos])
        row["boundary model"] = score(demos, pred)
        row["hybrid"] = score(demos, [segs[d.demo_id].boundaries if len(segs[d.demo_id].boundaries) == len(b) else b
                                      for d, b in zip(demos, pred)])
        if args.dp and name.startswith("unannotated"):
            dp, hybrid = [], []
            for d, b in tqdm(list(zip(demos, pred)), desc=f"DP {name}", unit="demo"):
                labels = list(segs[d.demo_id].labels or ())
                _, new = dp_align(ex, d, labels, data.store.demo(d.episode_id), cfg.model.max_segment_len)
                new = segs[d.demo_id].boundaries if new is None else new
                dp.append(new)
                hybrid.append(new if len(b) == len(labels) - 1 else b)
            row["pi_E DP to q's labels"] = score(demos, dp)
            row["hybrid (recomputed DP)"] = score(demos, hybrid)
        out[name] = row
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
