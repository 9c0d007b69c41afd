"""Expert replay on floor plans the simulator has never seen: the leave-floor-plans-out protocol.

    .venv/bin/python benchmarks/unseen_replay.py --set reporting [--per-type 2] [--seed 0] [--workers 2]

A seeded set of ALFRED train floor plans, `--per-type` of each room type (kitchens 1-30, living rooms
201-230, bedrooms 301-330, bathrooms 401-430), is held out. A temporary data directory outside the repo
(default /tmp/sl3-unseen-SET-SEED-K, reused when present) gets train = train minus those floor plans and
valid_unseen = their trajectories, with links to the real layouts and constants.json (no ALFRED data is
copied into the repository). Then the user's code path runs: `sl3 sim replay --split valid_unseen --data
TMPDIR` (its function, `sl3.sim.replay.replay_split`), so those scenes are built the unseen way
(sl3.sim.unseen: layout, the other episodes of the floor plan, the episode's own initial state, never its
own expert route).

Two disjoint sets, from one seeded permutation of each room type's train floor plans: `tuning` (the first
K per type) and `reporting` (the next K per type: the published figure, whose failures are not looked at
while changing the world model). `--set tuning-all` replays every train floor plan but the reporting set,
each treated as unseen in turn (its scene built from the layout and the floor plan's other train episodes,
exactly what a held-out set gives it), on the real data directory: the tuning signal, ~5,700 trajectories.
Prints success overall and per task type with n, the top failure reasons and the scene sources; `--json`
prints one object. `--no-other-episodes` (an ablation, tuning/reporting sets) builds the scenes from the
layout and the episode's own initial state only.
"""

from __future__ import annotations

import argparse
import gzip
import json
import random
import re
import sys
from collections import Counter
from pathlib import Path
from typing import Any

ROOM_TYPES = {"kitchen": (1, 30), "living room": (201, 230), "bedroom": (301, 330), "bathroom": (401, 430)}


def floor_plans_of(train: Path) -> list[str]:
    fps: set[str] = set()
    with gzip.open(train, "rt", encoding="utf-8") as f:
        for line in f:
            m = re.search(r'"floor_plan": *"(FloorPlan\d+)"', line)
            if m:
                fps.add(m.group(1))
    return sorted(fps)


def held_out(fps: list[str], which: str, per_type: int, seed: int) -> list[str]:
    """`per_type` floor plans of each room type: the first (tuning) or second (reporting) block of a seeded
    permutation, so the two sets are disjoint."""
    rng = random.Random(seed)
    out = []
    for lo, hi in ROOM_TYPES.values():
        room = [fp for fp in fps if lo <= int(fp[len("FloorPlan"):]) <= hi]
        rng.shuffle(room)
        k = 0 if which == "tuning" else per_type
        out += sorted(room[k : k + per_type], key=lambda fp: int(fp[len("FloorPlan"):]))
    return out


def make_data_dir(data: Path, out: Path, hold: list[str]) -> Path:
    """out/ with train (minus `hold`) and valid_unseen (`hold`'s trajectories); reused when complete."""
    done = out / "HELD_OUT.json"
    if done.exists() and json.loads(done.read_text()) == hold:
        return out
    out.mkdir(parents=True, exist_ok=True)
    keep = set(hold)
    with gzip.open(data / "train.jsonl.gz", "rt", encoding="utf-8") as f, \
         gzip.open(out / "train.jsonl.gz", "wt", encoding="utf-8", compresslevel=1) as tr, \
         gzip.open(out / "valid_unseen.jsonl.gz", "wt", encoding="utf-8", compresslevel=1) as vu:  # fmt: skip
        for line in f:
            m = re.search(r'"floor_plan": *"(FloorPlan\d+)"', line)
            (vu if m and m.group(1) in keep else tr).write(line)
    for name in ("layouts", "constants.json"):
        if not (out / name).exists():
            (out / name).symlink_to((data / name).resolve())
    done.write_text(json.dumps(hold))
    return out


def leave_each_out(data: Path, floor_plans: list[str], limit: int | None, workers: int) -> dict[str, Any]:
    """Replay train's trajectories of `floor_plans`, each floor plan treated as unseen (leave one floor plan
    out: its scene never uses another floor plan's evidence, nor the episode's own route)."""
    from sl3.alfred.data import load_split
    from sl3.sim.replay import replay_all, summarize
    from sl3.sim.scene import SceneLibrary
    from sl3.sim.unseen import read_episodes, scene_sources

    class LeaveEachOut(SceneLibrary):
        def is_unseen(self, floor_plan: str) -> bool:
            return floor_plan in keep

        def _unseen_episodes(self) -> dict[str, dict[str, Any]]:
            if self._episodes is None:
                self._episodes = read_episodes(self.data_dir, keep, splits=("train",))
            return self._episodes

    keep = set(floor_plans)
    trajs = [t for t in load_split(data, "train", limit=limit).trajectories if t.scene.floor_plan in keep]
    lib = LeaveEachOut(data)
    s = summarize("train (each floor plan unseen in turn)", replay_all(trajs, lib, workers, False, False))
    s["scene_sources"] = scene_sources(lib, trajs)
    return s


def without_other_episodes(tmp: Path, limit: int | None, workers: int) -> dict[str, Any]:
    """The ablation: valid_unseen replayed with scenes from the layout and the own initial state only."""
    from sl3.alfred.data import load_split
    from sl3.sim.replay import replay_all, summarize
    from sl3.sim.scene import SceneLibrary
    from sl3.sim.unseen import scene_sources

    class NoOtherEpisodes(SceneLibrary):
        def _unseen_episodes(self) -> dict[str, dict[str, Any]]:
            if self._episodes is None:
                self._episodes = {fp: {} for fp in super()._unseen_episodes()}
            return self._episodes

    trajs = load_split(tmp, "valid_unseen", limit=limit).trajectories
    lib = NoOtherEpisodes(tmp)
    s = summarize("valid_unseen (no other episodes)", replay_all(trajs, lib, workers, False, False))
    s["scene_sources"] = scene_sources(lib, trajs)
    return s


def render(s: dict[str, Any], hold: list[str], tmp: Path) -> str:
    lines = [f"held out ({len(hold)}): {' '.join(hold)}  (data dir {tmp})",
             f"valid_unseen replay success {100 * s['success_rate']:.2f}% of {s['trajectories']}"]
    for k, v in s["by_task_type"].items():
        lines.append(f"  {k:36s} {100 * v:6.2f}%  ({s['by_task_type_count'][k]})")
    lines.append("top failure reasons:")
    for (act, why), n in reasons(s["failures"]).most_common(12):
        lines.append(f"  {n:4d}  {act}: {why}")
    src = {k: v for k, v in s["scene_sources"].items() if k != "by_floor_plan"}
    lines.append(f"scene sources: {json.dumps(src)}")
    return "\n".join(lines)


def reasons(failures: list[dict[str, Any]]) -> Counter[tuple[str, str]]:
    """Failure reasons with the object's coordinates dropped ('FloorLamp|... is not visible')."""
    return Counter((f["action"], re.sub(r"\|[-+][\d.]+\|[-+][\d.]+\|[-+][\d.]+(\|\w+)?", "|...", f["reason"]))
                   for f in failures)


def main() -> int:
    from sl3.alfred.paths import resolve_data_dir
    from sl3.sim.replay import replay_split

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=None, help="the real ALFRED data directory")
    ap.add_argument("--set", choices=("tuning", "reporting", "tuning-all"), default="reporting")
    ap.add_argument("--per-type", type=int, default=2, help="floor plans held out per room type")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tmp", type=Path, default=None, help="temporary data directory (outside the repo)")
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--no-other-episodes", action="store_true", help="ablation: scenes without other episodes")
    args = ap.parse_args()
    data = resolve_data_dir(args.data)
    fps = floor_plans_of(data / "train.jsonl.gz")
    if args.set == "tuning-all":
        hold = sorted(set(fps) - set(held_out(fps, "reporting", args.per_type, args.seed)))
        s = leave_each_out(data, hold, args.limit, args.workers)
        s["held_out"], s["set"] = hold, args.set
        print(json.dumps(s) if args.json else render(s, hold, data))
        return 0
    hold = held_out(fps, args.set, args.per_type, args.seed)
    tmp = args.tmp or Path(f"/tmp/sl3-unseen-{args.set}-{args.seed}-{args.per_type}")
    if Path.cwd().resolve() in tmp.resolve().parents:
        raise SystemExit(f"{tmp}: the temporary data directory must be outside the repository")
    make_data_dir(data, tmp, hold)
    if args.no_other_episodes:
        s = without_other_episodes(tmp, args.limit, args.workers)
    else:
        s = replay_split(tmp, "valid_unseen", limit=args.limit, workers=args.workers, progress=False).summary
    s["held_out"] = hold
    s["set"] = args.set
    print(json.dumps(s) if args.json else render(s, hold, tmp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
