"""A temporary data directory where one real ALFRED train floor plan is unseen (for the unseen-scene tests).

train = a spread of other train trajectories, valid_unseen = every train trajectory of FLOOR_PLAN; links to
the real layouts and constants.json. Nothing is written into the repository.
"""

from __future__ import annotations

import gzip
import json
import re
from pathlib import Path
from typing import Any

FLOOR_PLAN = "FloorPlan330"  # a bedroom with 31 train trajectories
_FP = re.compile(r'"floor_plan": *"(FloorPlan\d+)"')


def make_unseen_dir(data: Path, out: Path, floor_plan: str = FLOOR_PLAN, n_train: int = 40) -> Path:
    train, held = [], []
    with gzip.open(data / "train.jsonl.gz", "rt", encoding="utf-8") as f:
        for line in f:
            m = _FP.search(line)
            (held if m and m.group(1) == floor_plan else train).append(line)
    out.mkdir(parents=True, exist_ok=True)
    with gzip.open(out / "train.jsonl.gz", "wt", encoding="utf-8") as g:
        g.writelines(train[:: max(1, len(train) // n_train)][:n_train])
    with gzip.open(out / "valid_unseen.jsonl.gz", "wt", encoding="utf-8") as g:
        g.writelines(held)
    for name in ("layouts", "constants.json"):
        (out / name).symlink_to((data / name).resolve())
    return out


def records(path: Path) -> list[dict[str, Any]]:
    with gzip.open(path, "rt", encoding="utf-8") as f:
        return [json.loads(line) for line in f if line.strip()]
