"""Presets and flags resolve to validated configs; bad flags are usage errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from sl3.errors import UsageError
from sl3.train.config import TrainConfig, preset_config
from sl3.train.setup import subset_demos


def test_presets() -> None:
    q = preset_config("quick")
    assert (q.backbone, q.max_demos, q.iterations) == ("tiny", 2000, 2)
    assert preset_config("default").max_demos is None
    p = preset_config("paper")
    assert p.backbone == "minilm" and p.max_demos is None


@pytest.mark.parametrize("bad", [dict(fraction=0.0), dict(variant="x"), dict(iterations=0), dict(backbone="gpt")])
def test_bad_values(bad: dict) -> None:
    with pytest.raises(UsageError):
        preset_config("quick", **bad)


def test_save_load(tmp_path: Path) -> None:
    c = preset_config("quick", fraction=0.2, seed=3)
    c.save(tmp_path / "c.json")
    assert TrainConfig.load(tmp_path / "c.json") == c


def test_subset_whole_trajectories(train_lines: list[str]) -> None:
    import json

    from sl3.alfred.demos import build_demonstrations
    from sl3.alfred.records import trajectory_from_dict

    demos = build_demonstrations(trajectory_from_dict(json.loads(x)) for x in train_lines)
    sub = subset_demos(demos, 50, seed=1)
    assert len(sub) == 50 and sub == subset_demos(demos, 50, seed=1)
    trajs = {d.trajectory.task_id for d in sub}
    full = [d for d in demos if d.trajectory.task_id in trajs]
    assert len(full) - len(sub) < 6  # whole trajectories, except perhaps the last one taken
