"""Per-epoch checkpoints inside an update phase, so a run killed in the middle of a long fit resumes from
its last finished epoch rather than from the start of the phase.

RUN/checkpoints/{phase}/{model}.pt holds, after each epoch of that model's fit: its weights, AdamW's state,
the batch-order generator, the best dev objective and weights so far, the epochs without improvement and
the epoch reached; `finished` once the fit is over (the weights then are the kept best). A resumed fit of a
finished model loads it and trains nothing; an unfinished one continues with the next epoch and reaches the
same weights as an uninterrupted run (dropout masks are drawn from a per-epoch seed, `sl3.train.fit`). The
phase's directory is removed when the phase's own checkpoint is written. A checkpoint that cannot be read is
reported and ignored: that model's fit restarts from the beginning of the phase, never from damaged state.
"""

from __future__ import annotations

import logging
import os
import shutil
from pathlib import Path
from typing import Any

import torch

from sl3.train.distributed import World, barrier

log = logging.getLogger(__name__)

KEYS = ("model", "optimizer", "generator", "best", "best_state", "bad_epochs", "epoch", "finished", "scaler")


class EpochCheckpoints:
    """The per-epoch state of the fits of one update phase (rank 0 writes; every rank reads)."""

    def __init__(self, directory: Path, world: World | None = None):
        self.directory = Path(directory)
        self.world = world or World()

    def path(self, name: str) -> Path:
        return self.directory / f"{name}.pt"

    def load(self, name: str) -> dict[str, Any] | None:
        p = self.path(name)
        if not p.exists():
            return None
        try:
            state = torch.load(p, map_location="cpu", weights_only=True)
        except Exception as exc:  # noqa: BLE001 - torch raises several kinds for a damaged file
            log.warning("%s: cannot read the epoch checkpoint (%s); %s's fit restarts from this phase's start",
                        p, str(exc).splitlines()[0] if str(exc) else type(exc).__name__, name)
            return None
        if not isinstance(state, dict) or set(state) != set(KEYS):
            log.warning("%s: not an epoch checkpoint of this version; %s's fit restarts from this phase's start",
                        p, name)
            return None
        return state

    def save(self, name: str, state: dict[str, Any]) -> None:
        if self.world.is_main:
            self.directory.mkdir(parents=True, exist_ok=True)
            tmp = self.path(name).with_suffix(".pt.tmp")
            torch.save(state, tmp)
            os.replace(tmp, self.path(name))
        barrier(self.world)

    def clear(self) -> None:
        if self.world.is_main and self.directory.exists():
            shutil.rmtree(self.directory)
        barrier(self.world)
