"""Which splits a data directory holds, and the one check every command makes before reading one.

Every command accepts any split present (valid_unseen included: a user who has it evaluates on it);
training and the manifest read train only, so the held-out split is never trained, tuned or selected on.
"""

from __future__ import annotations

from pathlib import Path

from sl3.alfred.data import available_splits
from sl3.errors import UsageError

__all__ = ["TRAINING_SPLITS", "require_split"]

# The splits a model may be fitted on; a floor plan none of them covers is an unseen floor plan.
TRAINING_SPLITS = ("train",)


def require_split(data_dir: Path | str, split: str) -> Path:
    """DATA/SPLIT.jsonl.gz, or a one-line UsageError naming the data directory and the splits it has."""
    path = Path(data_dir) / f"{split}.jsonl.gz"
    if not path.exists():
        have = ", ".join(available_splits(Path(data_dir))) or "none"
        raise UsageError(f"split {split!r} not found in {data_dir} (splits there: {have})")
    return path
