"""Soak the registered gymnasium env ("sl3/ALFRED-v0") with random actions and random object references.

usage: python benchmarks/soak_env.py [--steps 1000000] [--split valid_seen] [--seed 0] [--data DIR] [--json]

Prints steps, exceptions, steps/s (and resets, refused actions, observations outside the space); exits 1
when any step raised. The test suite runs 10^5 steps (tests/sim/test_soak.py); this is the longer soak, e.g.
`python benchmarks/soak_env.py --steps 1000000 --split train` (about 2 minutes on a quiet core).
"""

from __future__ import annotations

import argparse
import json
import sys

import gymnasium

import sl3.sim  # noqa: F401 - registers sl3/ALFRED-v0
from sl3.sim.soak import soak


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--split", default="valid_seen", help="any split the data directory has")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", default=None)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.steps < 1:
        ap.error("--steps must be >= 1")
    env = gymnasium.make("sl3/ALFRED-v0", split=args.split, data_dir=args.data)
    env.reset(seed=args.seed)  # loads the split and the scenes before the clock starts
    res = soak(env, args.steps, seed=args.seed)
    if args.json:
        print(json.dumps(res.to_json()))
    else:
        print(f"steps {res.steps:,}  exceptions {res.exceptions}  steps/s {res.steps_per_s:,.0f}  "
              f"(resets {res.resets:,}, refused {res.refused:,}, outside the space {res.outside_space}, "
              f"{res.wall_s:.1f} s)")
        for err in res.first_errors:
            print(err, file=sys.stderr)
    return 1 if res.exceptions or res.outside_space else 0


if __name__ == "__main__":
    sys.exit(main())
