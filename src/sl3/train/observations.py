"""Per-step observations of the training demonstrations, from the simulator's expert replay.

The simulator replays each expert trajectory and records the observation before every action
(`sl3.sim.replay`, compact form in an .npz cache); the store expands to dense tensors only the rows
that a segment needs, so memory stays that of the compact cache even on all of train. The observation
after a segment's last action (where pi_E must choose STOP) is the next segment's first observation, or
the trajectory's last one at the end.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Iterable

import numpy as np
import torch

from sl3.alfred.records import Trajectory
from sl3.domain.observations import Observations


class ObservationStore:
    """Dense observation rows on demand from an `sl3.sim.replay.ObservationCache`."""

    def __init__(self, cache) -> None:  # noqa: ANN001
        self.cache = cache

    def __contains__(self, task_id: str) -> bool:
        return task_id in self.cache

    def __len__(self) -> int:
        return len(self.cache)

    def num_steps(self, task_id: str) -> int:
        return self.cache.num_steps(task_id)

    def rows(self, task_id: str, steps: np.ndarray) -> Observations:
        """Observation rows at the given step indices (clamped to the trajectory's last step)."""
        feats, mask, state = self.cache.rows(task_id, steps)
        return Observations(torch.from_numpy(feats), torch.from_numpy(mask), torch.from_numpy(state))

    def demo(self, task_id: str) -> Observations:
        """All rows of a trajectory: obs_feats (T, K, F), obs_mask (T, K), state_feats (T, S)."""
        return self.rows(task_id, np.arange(self.num_steps(task_id)))

    def segment(self, task_id: str, start: int, n_actions: int) -> Observations:
        """Rows start .. start + n_actions (n_actions + 1 rows, the last clamped to the trajectory's end)."""
        return self.rows(task_id, np.arange(start, start + n_actions + 1))


def build_store(trajectories: Iterable[Trajectory], data_dir: Path, cache_path: Path) -> ObservationStore:
    """Read the observation cache at `cache_path`, replaying (and adding) whatever trajectories it lacks."""
    from sl3.sim.replay import ObservationCache, replay_all, write_observation_cache
    from sl3.sim.scene import SceneLibrary

    trajs = list(trajectories)
    wanted = {t.task_id for t in trajs}
    cache_path = Path(cache_path)
    if cache_path.exists():
        cache = ObservationCache(cache_path)
        if all(t in cache for t in wanted):
            return ObservationStore(cache)
    print(f"replaying {len(trajs)} expert trajectories in the simulator for their observations "
          f"(cached in {cache_path}) ...", file=sys.stderr)
    results = replay_all(trajs, SceneLibrary(data_dir), workers=2, keep_obs=True)
    failed = [r for r in results if not r.success]
    if failed:
        print(f"warning: {len(failed)} expert replays failed; their observations after the failure repeat the "
              f"last one (first: {failed[0].failure})", file=sys.stderr)
    write_observation_cache(cache_path, "train", results)
    return ObservationStore(ObservationCache(cache_path))
