"""Seeds of a run's phases: each phase reseeds every RNG from (seed, phase), so a resumed run reaches the
same models as an uninterrupted one."""

from __future__ import annotations

import hashlib
import random

import numpy as np
import torch


def phase_seed(seed: int, phase: str) -> int:
    return int.from_bytes(hashlib.sha256(f"{seed}/{phase}".encode()).digest()[:4], "little")


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)
