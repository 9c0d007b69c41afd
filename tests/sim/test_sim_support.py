"""Shared, cached inputs for the simulator tests (real ALFRED data, small)."""

from __future__ import annotations

from functools import lru_cache

from sl3.alfred.data import load_split
from sl3.alfred.paths import resolve_data_dir
from sl3.alfred.records import Trajectory
from sl3.sim.scene import SceneLibrary
from sl3.sim.world import World


@lru_cache(maxsize=1)
def data_dir():
    return resolve_data_dir(None)


@lru_cache(maxsize=1)
def samples() -> tuple[Trajectory, ...]:
    """One trajectory per task type: the 7 official raw samples when present, else the first of each type."""
    root = data_dir() / "raw_samples"
    if root.is_dir():
        from sl3.alfred.official import load_official

        got = load_official(root, "train").trajectories
        if len(got) == 7:
            return tuple(got)
    seen: dict[str, Trajectory] = {}
    for t in load_split(data_dir(), "train", limit=300).trajectories:
        seen.setdefault(t.task_type, t)
    return tuple(seen.values())


@lru_cache(maxsize=1)
def train_head() -> tuple[Trajectory, ...]:
    return load_split(data_dir(), "train", limit=40).trajectories


@lru_cache(maxsize=1)
def library() -> SceneLibrary:
    """Scenes built from the test trajectories only (no disk cache, fast)."""
    return SceneLibrary.from_trajectories(data_dir(), list(samples()) + list(train_head()))


def world(t: Trajectory) -> World:
    lib = library()
    return World(lib.for_trajectory(t), t, lib.constants)


def by_type(task_type: str) -> Trajectory:
    return next(t for t in samples() if t.task_type == task_type)
