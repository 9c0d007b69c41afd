"""`sl3 data ...` from the command line: JSON output, exit codes, clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sl3.cli import main
from tests.conftest import write_split


def test_stats_json(train_lines: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = write_split(tmp_path, "train", train_lines[:30])
    assert main(["data", "stats", "--data", str(d), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["trajectories"] == 30
    assert set(out) >= {"trajectories", "demonstrations", "actions", "subgoal_types", "task_types", "skipped"}
    assert set(out["actions"]) == {"mean", "median", "max"}


def test_stats_readable_and_limit(data_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["data", "stats", "--data", str(data_dir), "--split", "valid_seen", "--limit", "10"]) == 0
    assert "trajectories     10" in capsys.readouterr().out


def test_missing_split_and_data_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["data", "stats", "--data", str(tmp_path), "--split", "nope"]) == 2
    assert "split 'nope' not found" in capsys.readouterr().err
    assert main(["data", "stats", "--data", str(tmp_path / "absent")]) == 2
    err = capsys.readouterr().err
    # names the missing directory and says how to get the data
    assert str(tmp_path / "absent") in err and "sl3 data fetch" in err


def test_strict_exit_2(train_lines: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = write_split(tmp_path, "train", [train_lines[0], "[1, 2]\n"])
    assert main(["data", "stats", "--data", str(d), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["skipped"] == {"invalid_json": 1}
    assert main(["data", "stats", "--data", str(d), "--strict"]) == 2
    assert "train.jsonl.gz:2" in capsys.readouterr().err


def test_convert_and_split(data_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`data convert` on the fixture's two official raw samples, then `data split` of what it wrote: every
    demonstration (one per trajectory and annotation) lands in exactly one part."""
    from sl3.alfred.data import load_split

    out = tmp_path / "conv"
    assert main(["data", "convert", str(data_dir / "raw_samples"), str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["trajectories"] == {"train": 2}
    assert main(["data", "split", "--data", str(out), "--fraction", "0.5", "--out", str(tmp_path / "m.json"),
                 "--dev-fraction", "0.2", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    demos = sum(len(t.anns) for t in load_split(out, "train").trajectories)
    assert demos > 2 and res["annotated"] + res["unannotated"] + res["dev"] == demos
    assert main(["data", "convert", str(tmp_path / "nothing"), str(out)]) == 2


def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["data", "stats", "--bogus"]) == 2
    assert main(["nosuchverb"]) == 2
    assert main(["--version"]) == 0
