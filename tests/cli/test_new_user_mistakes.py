"""The mistakes a new user makes on a trained run, and their neighbours: each exits 2
with one line naming what is wrong and what to do, never a traceback, and changes nothing on disk."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.cli.support import assert_clean, copy_run, run_cli, snapshot


def _fails(argv: list[str], *words: str, only_line: bool = True) -> str:
    rc, _, err = run_cli(argv)
    assert rc == 2, (argv, rc, err)
    assert_clean(rc, err, argv, only_line=only_line)
    for w in words:
        assert w in err, (w, err)
    return err


@pytest.fixture()
def run(tiny_run: Path, tmp_path: Path) -> Path:
    return copy_run(tiny_run, tmp_path / "run")


def test_truncated_executor_weights(run: Path) -> None:
    w = run / "models" / "executor" / "model.safetensors"
    w.write_bytes(w.read_bytes()[:1000])
    before = snapshot(run)
    for argv in (["evaluate", "--run", str(run), "--sections", "plan", "--limit", "1"],
                 ["plan", "go to the sink", "--run", str(run)], ["train", "--resume", str(run)]):
        _fails(argv, "model.safetensors", "truncated", "retrain")
    assert snapshot(run) == before


def test_deleted_controller_weights(run: Path) -> None:
    (run / "models" / "controller" / "model.safetensors").unlink()
    _fails(["plan", "go to the sink", "--run", str(run)], "controller/model.safetensors", "missing")


def test_half_written_model_config(run: Path) -> None:
    c = run / "models" / "executor" / "config.json"
    c.write_text(c.read_text()[:100])
    _fails(["plan", "go to the sink", "--run", str(run)], "executor/config.json", "not valid JSON")


@pytest.mark.parametrize("goal", ["", "   ", "\t\n"])
def test_empty_goal(tiny_run: Path, goal: str) -> None:
    _fails(["plan", goal, "--run", str(tiny_run)], "GOAL", "non-empty")


@pytest.mark.parametrize("limit", ["-1", "0", "x", "1.5"])
def test_evaluate_limit(tiny_run: Path, limit: str) -> None:
    _fails(["evaluate", "--run", str(tiny_run), f"--limit={limit}"], "--limit")


@pytest.mark.parametrize("threads", ["0", "-2", "x", "1.5"])
def test_evaluate_threads(tiny_run: Path, threads: str) -> None:
    _fails(["evaluate", "--run", str(tiny_run), f"--num_threads={threads}"], "--num_threads")


def test_evaluate_runs_on_the_threads_asked_for(tiny_run: Path) -> None:
    import torch

    before = torch.get_num_threads()
    try:
        rc, out, err = run_cli(["evaluate", "--run", str(tiny_run), "--sections", "plan", "--limit", "1",
                                "--num_threads", "1", "--json"])
        assert rc == 0, err
        assert torch.get_num_threads() == 1 and "plan" in json.loads(out)
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("device", ["tpu9", "cuda:99", "", "gpu"])
def test_train_device(tmp_path: Path, device: str) -> None:
    import torch

    if device == "cuda:99" and not torch.cuda.is_available():
        device = "cuda"  # no GPU here: plain cuda must be refused too
    _fails(["train", "--preset", "micro", "--device", device, "--out", str(tmp_path / "r")], "--device")
    assert not (tmp_path / "r").exists()


def test_out_naming_a_file(tmp_path: Path) -> None:
    f = tmp_path / "notes.txt"
    f.write_text("mine")
    _fails(["train", "--out", str(f)], "--out", "existing file")
    _fails(["train", "--out", str(f / "run")], "is a file")
    _fails(["reproduce", "--out", str(f)], "--out")
    assert f.read_text() == "mine"


def test_out_naming_a_foreign_directory(tmp_path: Path, small_data: Path) -> None:
    (tmp_path / "photos").mkdir()
    (tmp_path / "photos" / "a.jpg").write_bytes(b"x")
    _fails(["train", "--preset", "micro", "--out", str(tmp_path / "photos"), "--data", str(small_data)],
           "not empty and holds no run")
    assert sorted(p.name for p in (tmp_path / "photos").iterdir()) == ["a.jpg"]


def test_run_that_is_not_a_run(tmp_path: Path, tiny_run: Path) -> None:
    (tmp_path / "empty").mkdir()
    (tmp_path / "file").write_text("x")
    for bad in (tmp_path / "empty", tmp_path / "file", tmp_path / "absent"):
        for argv in (["evaluate", "--run", str(bad)], ["plan", "a goal", "--run", str(bad)],
                     ["train", "--resume", str(bad)]):
            _fails(argv, str(bad))
    _fails(["models", "show", str(tmp_path / "empty")], "config.json")


def test_resume_of_a_finished_run_changes_nothing(run: Path) -> None:
    before = snapshot(run)
    rc, _, err = run_cli(["train", "--resume", str(run)])
    assert rc == 0 and "nothing to resume" in err and snapshot(run) == before


def test_train_into_a_finished_run_is_refused(run: Path, small_data: Path) -> None:
    before = snapshot(run)
    _fails(["train", "--preset", "micro", "--out", str(run), "--data", str(small_data)], "--resume")
    _fails(["train", "--resume", str(run), "--out", str(run)], "not both")
    _fails(["train", "--resume", str(run), "--model.d_model=8"], "drop --model.d_model=8")
    assert snapshot(run) == before


def test_failed_evaluate_keeps_an_earlier_result(run: Path) -> None:
    out = run.parent / "result.json"
    out.write_text(json.dumps({"earlier": True}))
    (run / "models" / "executor" / "model.safetensors").write_bytes(b"")
    _fails(["evaluate", "--run", str(run), "--sections", "plan", "--limit", "1", "--out", str(out)],
           "model.safetensors")
    assert json.loads(out.read_text()) == {"earlier": True}
    _fails(["evaluate", "--run", str(run), "--out", str(run)], "is a directory")


def test_nested_config_flags_out_of_range(tmp_path: Path) -> None:
    for flag in ("--model.dropout=1.5", "--optim.lr=-1", "--optim.batch_size=0", "--model.d_model=0",
                 "--data.dev_fraction=1", "--optim.patience=0", "--model.n_heads=3", "--optim.lr=nan",
                 "--seed=-3", "--model.layers=x", "--num_threads=0"):
        _fails(["train", "--preset", "micro", "--out", str(tmp_path / "r"), flag], flag.split("=")[0].lstrip("-"))
    assert not (tmp_path / "r").exists()


def test_edited_run_config(run: Path) -> None:
    cfg = json.loads((run / "config.json").read_text())
    cfg["optim"]["batch_size"] = -4
    (run / "config.json").write_text(json.dumps(cfg))
    _fails(["train", "--resume", str(run)], "config.json", "--optim.batch_size", "restore")
    _fails(["plan", "a goal", "--run", str(run)], "config.json")


def test_damaged_state_manifest_metrics(run: Path) -> None:
    (run / "state.json").write_text('{"done": ["it1.segment", "it9.update"]}')
    _fails(["train", "--resume", str(run)], "state.json", "re-run `sl3 train --resume")
    (run / "state.json").write_text('{"done": ["it1.segment"]}')
    (run / "manifest.json").write_text('{"seed": 0}')
    _fails(["train", "--resume", str(run)], "manifest.json", "missing key")
    (run / "manifest.json").unlink()
    with open(run / "metrics.jsonl", "a") as f:
        f.write("[1, 2]\n")
    _fails(["train", "--resume", str(run)], "metrics.jsonl:", "delete that line")


def test_help_of_every_verb() -> None:
    for argv in (["--help"], ["train", "--help"], ["evaluate", "--help"], ["plan", "--help"],
                 ["reproduce", "--help"], ["models", "show", "--help"], ["data", "stats", "--help"],
                 ["segment", "--help"], ["sim", "replay", "--help"]):
        rc, out, err = run_cli(argv)
        assert rc == 0 and "usage:" in out and not err, argv


def test_a_run_from_an_older_observation_is_named(run: Path) -> None:
    c = run / "models" / "executor" / "config.json"
    meta = json.loads(c.read_text())
    meta["config"]["obs_dim"] -= 2  # as a run trained before the observation gained its far columns
    c.write_text(json.dumps(meta))
    _fails(["plan", "go to the sink", "--run", str(run)], "executor/config.json", "width F=", "train the run again")
