"""Shared fixtures: the small ALFRED data directory in the repository, the full splits when present, and small
slices of them.

Every test runs on `tests/fixtures/alfred` (a few floor plans of real ALFRED data, made by
tests/fixtures/make_alfred_fixture.py) unless it asks for `full_data`: then it runs on the full splits where sl3
finds them ($SL3_DATA, else ../shared/data/alfred, else the user data directory that `sl3 data fetch` writes) and
is skipped, with one line naming `sl3 data fetch`, where they are absent. For the test process $SL3_DATA names
the fixture, so that code which looks data up by itself reads the same small directory on every machine."""

from __future__ import annotations

import gzip
import json
import os
from pathlib import Path

import pytest

from sl3.alfred.paths import ENV_VAR, find_data_dir

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "alfred"
# looked up before the test process points $SL3_DATA at the fixture: the user's own full data, if any
_FOUND = find_data_dir(None)
FULL: Path | None = _FOUND.path if _FOUND is not None and (_FOUND.path / "train.jsonl.gz").exists() else None
os.environ[ENV_VAR] = str(FIXTURE)
NO_FULL_DATA = ("needs the full ALFRED splits, not found ($SL3_DATA, ../shared/data/alfred, user data dir): "
                "get them with `sl3 data fetch`")


def pytest_report_header(config: pytest.Config) -> str:
    full = f"{FULL} ({_FOUND.why})" if FULL is not None and _FOUND is not None else "absent (tests that need it skip)"
    return f"sl3 data: fixture {FIXTURE}; full splits: {full}"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    # a test that asks for the full splits carries the marker, so `-m "not full_data"` selects the rest
    for item in items:
        if {"full_data", "train_full"} & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.full_data)


@pytest.fixture(scope="session")
def full_data() -> Path:
    """The full ALFRED splits (train 6,574 and valid_seen 251 trajectories); skips the test when absent."""
    if FULL is None:
        pytest.skip(NO_FULL_DATA)
    return FULL


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The fixture data directory: real ALFRED trajectories of six floor plans, in sl3's compact form."""
    return FIXTURE


@pytest.fixture(scope="session")
def train_lines(data_dir: Path) -> list[str]:
    """The raw lines of the fixture's train.jsonl.gz (all 7 task types), for crafting small data directories."""
    with gzip.open(data_dir / "train.jsonl.gz", "rt") as f:
        return f.readlines()


@pytest.fixture(scope="session")
def train_full(full_data: Path):
    from sl3.alfred.data import load_split

    return load_split(full_data, "train")


def write_split(tmp: Path, split: str, objs_or_lines: list, data_dir: Path | None = None) -> Path:
    """Write a tiny data directory with one split (and links to the real layouts/constants)."""
    tmp.mkdir(parents=True, exist_ok=True)
    with gzip.open(tmp / f"{split}.jsonl.gz", "wt") as f:
        for o in objs_or_lines:
            f.write(o if isinstance(o, str) else json.dumps(o) + "\n")
    if data_dir is not None:
        for name in ("layouts", "constants.json"):
            if not (tmp / name).exists():
                (tmp / name).symlink_to(data_dir / name)
    return tmp


def data_subset(data_dir: Path, out: Path, counts: dict[str, int], link: tuple[str, ...] = (),
                copy: tuple[str, ...] = ()) -> Path:
    """The first counts[split] trajectories of each split of `data_dir` in `out` (never in the repo), with the
    named files or folders linked to the real ones or copied."""
    import shutil

    for split, n in counts.items():
        with gzip.open(data_dir / f"{split}.jsonl.gz", "rt") as f, gzip.open(out / f"{split}.jsonl.gz", "wt") as g:
            for _, line in zip(range(n), f):
                g.write(line)
    for name in link:
        (out / name).symlink_to(data_dir / name)
    for name in copy:
        shutil.copy(data_dir / name, out / name)
    return out


@pytest.fixture(scope="session")
def tiny_data(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """train (first 30 trajectories) and valid_seen (first 10) of the fixture in a temporary directory."""
    return data_subset(data_dir, tmp_path_factory.mktemp("alfred_tiny"), {"train": 30, "valid_seen": 10},
                       copy=("constants.json",))


@pytest.fixture(scope="session")
def small_data(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The fixture's first 40 train and 10 valid_seen trajectories, with links to its layouts and constants."""
    return data_subset(data_dir, tmp_path_factory.mktemp("alfred_small"), {"train": 40, "valid_seen": 10},
                       link=("layouts", "constants.json"))


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory: pytest.TempPathFactory, small_data: Path) -> Path:
    """A tiny trained run shared by the CLI, API and example tests (tests copy it before changing anything):
    the micro preset on `small_data`, 12 demonstrations, one iteration of one epoch (a few seconds), with its
    observation cache inside the run. Trained once per session."""
    from tests.cli.support import run_cli

    run = tmp_path_factory.mktemp("tiny_run") / "run"
    rc, _, err = run_cli(["train", "--preset", "micro", "--epochs", "1", "--max-demos", "12", "--iterations", "1",
                          "--optim.q_init_epochs=1", "--num_threads=1", "--out", str(run), "--data", str(small_data)])
    assert rc == 0, err[-2000:]
    return run
