"""Observation caches: a damaged .npz (truncated at a random byte, bytes flipped, emptied, replaced, or a
consistent-looking file whose arrays disagree) is never trusted: `open_valid_cache` refuses it or yields
exactly the original observations, and `build_store` replays the experts to rebuild it."""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from sl3.alfred.data import load_split
from sl3.domains.alfred import build_store
from sl3.domains.cache_check import open_valid_cache
from sl3.sim.replay import replay_all, write_observation_cache
from sl3.sim.scene import SceneLibrary
from tests.cli.support import corrupt_bytes

COUNTS = {"refused": 0, "identical": 0}


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory, data_dir: Path) -> tuple[Path, list]:
    trajs = list(load_split(data_dir, "valid_seen", limit=3).trajectories)
    path = tmp_path_factory.mktemp("obs") / "obs.npz"
    # the scene library build_store replays with, so that a rebuilt cache equals this one
    write_observation_cache(path, "valid_seen", replay_all(trajs, SceneLibrary(data_dir), workers=1,
                                                           progress=False))
    return path, trajs


def _same(a, b) -> bool:
    return list(a) == list(b) and all(np.array_equal(x, y) for t in a for x, y in zip(a[t], b[t]))


def test_damaged_caches_are_refused_or_identical(cache: tuple[Path, list]) -> None:
    path, _ = cache
    data = path.read_bytes()
    ref, why = open_valid_cache(path)
    assert ref is not None, why

    @settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
    @given(c=corrupt_bytes(data))
    def check(c: tuple[str, bytes]) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            bad = Path(tmp) / "obs.npz"
            bad.write_bytes(c[1])
            got, why = open_valid_cache(bad)
            if got is None:
                assert why and "\n" not in why
                COUNTS["refused"] += 1
            else:  # a flip in a zip header field nothing reads: the observations are the original ones
                assert _same(got, ref), c[0]
                COUNTS["identical"] += 1

    check()
    print(f"\n  observation cache: refused {COUNTS['refused']}, identical {COUNTS['identical']}")


def test_inconsistent_arrays_are_refused(cache: tuple[Path, list], tmp_path: Path) -> None:
    path, _ = cache
    z = dict(np.load(path, allow_pickle=False))
    for key, bad in (("step_offsets", z["step_offsets"][::-1]), ("obj_cls", z["obj_cls"] + 500),
                     ("obj_offsets", z["obj_offsets"][:-1]), ("state", z["state"][:, :3]),
                     ("obj_rows", np.full_like(z["obj_rows"], np.nan)), ("task_ids", z["task_ids"][[0, 0, 0]])):
        p = tmp_path / f"{key}.npz"
        np.savez(p, **{**z, key: bad})
        got, why = open_valid_cache(p)
        assert got is None and why, key


def test_build_store_rebuilds_a_damaged_cache(cache: tuple[Path, list], data_dir: Path, tmp_path: Path,
                                              caplog: pytest.LogCaptureFixture) -> None:
    path, trajs = cache
    ref, _ = open_valid_cache(path)
    bad = tmp_path / "obs.npz"
    bad.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    with caplog.at_level(logging.WARNING, logger="sl3"):
        store = build_store(trajs, data_dir, bad)
    assert "damaged" in caplog.text and str(bad) in caplog.text
    assert _same(store.cache, ref)
    assert open_valid_cache(bad)[0] is not None  # the rebuilt file is whole
