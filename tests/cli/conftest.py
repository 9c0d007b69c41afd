"""A tiny trained run shared by the CLI tests of this package (tests copy it before changing anything):
the micro preset on a data directory of 40 train and 10 valid_seen trajectories, 12 demonstrations, one
iteration of one epoch (a few seconds), with its observation cache inside the run."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.cli.support import run_cli
from tests.conftest import data_subset


@pytest.fixture(scope="session")
def small_data(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first 40 train and 10 valid_seen trajectories, with links to the real layouts and constants."""
    return data_subset(data_dir, tmp_path_factory.mktemp("alfred_small"), {"train": 40, "valid_seen": 10},
                       link=("layouts", "constants.json"))


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory: pytest.TempPathFactory, small_data: Path) -> Path:
    run = tmp_path_factory.mktemp("tiny_run") / "run"
    rc, _, err = run_cli(["train", "--preset", "micro", "--epochs", "1", "--max-demos", "12", "--iterations", "1",
                          "--optim.q_init_epochs=1", "--num_threads=1", "--out", str(run), "--data", str(small_data)])
    assert rc == 0, err[-2000:]
    return run
