"""A temporary data directory where one real ALFRED train floor plan is unseen (for the unseen-scene tests).

train = a spread of other train trajectories, valid_unseen = every train trajectory of FLOOR_PLAN; links to
the real layouts and constants.json. Nothing is written into the repository. FLOOR_PLAN is read from the
test fixture (tests/fixtures/alfred), so that its layout is there on every machine.
"""

from __future__ import annotations

import gzip
import json
import re
from collections import Counter
from pathlib import Path
from typing import Any

_FP = re.compile(r'"floor_plan": *"(FloorPlan\d+)"')
FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "alfred"


def train_floor_plans(data: Path) -> Counter[str]:
    """Train trajectories per floor plan of a data directory."""
    with gzip.open(data / "train.jsonl.gz", "rt", encoding="utf-8") as f:
        return Counter(m.group(1) for line in f if (m := _FP.search(line)))


# the fixture's floor plan with the most train trajectories (FloorPlan1, a kitchen with 23): as many other
# episodes as the fixture offers for the unseen reconstruction
FLOOR_PLAN = train_floor_plans(FIXTURE).most_common(1)[0][0]


def make_unseen_dir(data: Path, out: Path, floor_plan: str = FLOOR_PLAN, n_train: int = 40) -> Path:
    """`out` with train = n_train trajectories spread over the other floor plans, valid_unseen = every train
    trajectory of `floor_plan`, and links to `data`'s layouts and constants.json."""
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
    """The records of a .jsonl.gz split file."""
    with gzip.open(path, "rt", encoding="utf-8") as f:
        return [json.loads(line) for line in f if line.strip()]
