"""`sl3 evaluate --split valid_unseen` runs end to end on a data directory that has the split (a real train
floor plan held out as unseen), says its scenes' sources, and an unknown split is one line, exit 2."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from sl3.cli import main
from tests.sim.unseen_data import FLOOR_PLAN, make_unseen_dir, records


@pytest.fixture(scope="module")
def tiny_run(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Any:
    """A seq2seq micro-run (one epoch, 16 demonstrations) trained on the directory's train split only."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SL3_CACHE", str(tmp_path_factory.mktemp("cache")))
        data = make_unseen_dir(data_dir, tmp_path_factory.mktemp("unseen"))
        run = tmp_path_factory.mktemp("runs") / "s2s"
        assert main(["train", "--preset", "micro", "--algorithm.policy=seq2seq", "--max-demos", "16", "--epochs", "1",
                     "--data", str(data), "--out", str(run)]) == 0
        yield data, run


def test_evaluate_on_valid_unseen(tiny_run: tuple[Path, Path], capsys: pytest.CaptureFixture[str]) -> None:
    data, run = tiny_run
    capsys.readouterr()
    assert main(["evaluate", "--run", str(run), "--split", "valid_unseen", "--data", str(data), "--limit", "2",
                 "--sections", "end_to_end", "--json"]) == 0  # (online: ~6 s a demo on a loaded machine)
    out = json.loads(capsys.readouterr().out)
    assert out["split"] == "valid_unseen" and out["trajectories"] == 2
    assert out["end_to_end"]["success_rate"]["n"] == 2 and len(out["end_to_end"]["episodes"]) == 2
    src = out["scene_sources"]
    held = len(records(data / "valid_unseen.jsonl.gz"))  # every train trajectory of FLOOR_PLAN
    assert src["unseen_floor_plans"] == [FLOOR_PLAN] and not src["own_expert_route"]
    assert held > 2 and src["other_episodes"] == held - 1


def test_evaluate_unknown_split(tiny_run: tuple[Path, Path], capsys: pytest.CaptureFixture[str]) -> None:
    data, run = tiny_run
    capsys.readouterr()
    assert main(["evaluate", "--run", str(run), "--split", "test_unseen", "--data", str(data)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "test_unseen" in err[0] and "valid_unseen" in err[0]  # the splits there are named


def test_eval_demos_names_the_data_dir_and_its_splits(tiny_run: tuple[Path, Path]) -> None:
    from sl3.errors import UsageError
    from sl3.evaluate.runner import eval_demos

    data, _ = tiny_run
    with pytest.raises(UsageError, match=r"test_unseen.*splits there: train, valid_unseen") as e:
        eval_demos(data, "test_unseen", None, False)
    assert str(data) in str(e.value)
    assert len(eval_demos(data, "valid_unseen", 3, False)) == 3
