"""Time the expert replay of a split (with the observation cache) and print its figures.

usage: python benchmarks/bench_replay.py [--split train] [--limit N] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

from sl3.alfred.paths import resolve_data_dir
from sl3.sim.replay import replay_split


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--split", default="train")
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--data", default=None)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as out:
        t0 = time.time()
        run = replay_split(resolve_data_dir(args.data), args.split, limit=args.limit, out_dir=out,
                           workers=args.workers, progress=False)  # fmt: skip
        wall = time.time() - t0
    s = run.summary
    steps = sum(len(r.obs[0]) for r in run.results if r.obs is not None)
    print(json.dumps({
        "split": s["split"], "trajectories": s["trajectories"], "steps": steps, "workers": args.workers,
        "wall_s": round(wall, 1), "steps_per_s": round(steps / wall, 1), "success_rate": round(s["success_rate"], 4),
        "false_accept_rate": round(s["false_accept_rate"], 4),
    }))  # fmt: skip


if __name__ == "__main__":
    main()
