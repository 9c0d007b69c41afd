"""Fixtures: a tiny data directory built from the first lines of the real ALFRED train split."""

from __future__ import annotations

import gzip
import shutil
from pathlib import Path

import pytest

from sl3.alfred.paths import resolve_data_dir


@pytest.fixture(scope="session")
def real_data() -> Path:
    try:
        return resolve_data_dir(None)
    except Exception as exc:  # noqa: BLE001 - say why, visibly
        pytest.skip(f"real ALFRED data not found ({exc})")


@pytest.fixture(scope="session")
def tiny_data(real_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """train (first 30 trajectories) and valid_seen (first 10) in a temporary directory; never in the repo."""
    out = tmp_path_factory.mktemp("alfred_tiny")
    for split, n in (("train", 30), ("valid_seen", 10)):
        with gzip.open(real_data / f"{split}.jsonl.gz", "rt") as f, gzip.open(out / f"{split}.jsonl.gz", "wt") as g:
            for _, line in zip(range(n), f):
                g.write(line)
    shutil.copy(real_data / "constants.json", out / "constants.json")
    return out
