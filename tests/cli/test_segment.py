"""`sl3 segment --method ...`, `sl3 segment show` and `sl3 segment score` on a tiny real data dir, and the
split and data a segmentations file records."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sl3.alfred.data import split_digest
from sl3.cli import main
from sl3.segmentation.io import read_header, read_segmentations
from tests.cli.support import assert_clean, run_cli
from tests.conftest import data_subset


def test_gold_write_score_show(tiny_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "gold.jsonl"
    assert main(["segment", "--method", "gold", "--split", "train", "--data", str(tiny_data), "--out", str(out)]) == 0
    segs = read_segmentations(out)
    assert len(segs) >= 30 and all(s.method == "gold" and s.labels is not None for s in segs)
    capsys.readouterr()
    assert main(["segment", "score", str(out), "--data", str(tiny_data), "--split", "train", "--json"]) == 0
    scores = json.loads(capsys.readouterr().out)
    for key in ("accuracy", "boundary_precision", "boundary_recall", "boundary_f1", "boundary_precision_tol1",
                "boundary_recall_tol1", "boundary_f1_tol1", "segment_count_error"):
        assert key in scores
    assert scores["accuracy"] == 1.0 and scores["boundary_f1"] == 1.0 and scores["segment_count_error"] == 0.0
    assert main(["segment", "show", str(out), "--index", "0", "--data", str(tiny_data), "--split", "train"]) == 0
    text = capsys.readouterr().out
    assert segs[0].demo_id in text and "[1] " in text and f"[{segs[0].num_segments}] " in text
    assert "move ahead" in text or "rotate" in text or "look" in text


def test_hmm_write_and_score(tiny_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "hmm.jsonl"
    argv = ["segment", "--method", "hmm", "--split", "valid_seen", "--fit-split", "train",
            "--data", str(tiny_data), "--out", str(out)]
    assert main(argv) == 0
    segs = read_segmentations(out)
    assert segs and all(s.method == "hmm" and s.labels is None for s in segs)
    capsys.readouterr()
    assert main(["segment", "score", str(out), "--data", str(tiny_data), "--split", "valid_seen"]) == 0
    assert "action accuracy" in capsys.readouterr().out


def test_usage_errors(tiny_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = str(tmp_path / "x.jsonl")
    assert main(["segment", "--method", "dp", "--split", "train", "--out", out, "--data", str(tiny_data)]) == 2
    assert "dp needs a trained run" in capsys.readouterr().err
    assert main(["segment", "--method", "dp", "--split", "train", "--out", out, "--run", str(tmp_path)]) == 2
    assert "not a run directory" in capsys.readouterr().err
    assert main(["segment", "--split", "train"]) == 2
    assert "--method" in capsys.readouterr().err
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"demo_id": "nope:0", "n_actions": 3, "boundaries": [1], "labels": null, "method": "hmm"}\n')
    assert main(["segment", "score", str(bad), "--data", str(tiny_data), "--split", "train"]) == 2
    assert "nope:0" in capsys.readouterr().err
    assert main(["segment", "show", str(bad), "--index", "5", "--data", str(tiny_data)]) == 2


@pytest.fixture(scope="module")
def valid_seen_gold(tiny_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Gold segmentations of tiny_data's valid_seen, written by `sl3 segment` (so they record their split)."""
    out = tmp_path_factory.mktemp("vs") / "gold_vs.jsonl"
    assert main(["segment", "--method", "gold", "--split", "valid_seen", "--data", str(tiny_data),
                 "--out", str(out)]) == 0
    return out


def test_a_written_file_records_its_split_and_data(tiny_data: Path, valid_seen_gold: Path) -> None:
    header = read_header(valid_seen_gold)
    assert header is not None and header.split == "valid_seen" and header.data is not None
    assert header.data.path == str(tiny_data.resolve())
    assert header.data.id == split_digest(tiny_data, "valid_seen") != split_digest(tiny_data, "train")


def test_show_and_score_read_the_recorded_split(tiny_data: Path, valid_seen_gold: Path) -> None:
    rc, out, err = run_cli(["segment", "score", str(valid_seen_gold), "--data", str(tiny_data), "--json"])
    assert rc == 0, err
    scores = json.loads(out)
    assert scores["split"] == "valid_seen" and scores["accuracy"] == 1.0 and "warning" not in err
    rc, out, err = run_cli(["segment", "show", str(valid_seen_gold), "--index", "0", "--data", str(tiny_data)])
    assert rc == 0 and read_segmentations(valid_seen_gold)[0].demo_id in out, err
    # the flag that agrees with the file is fine
    assert run_cli(["segment", "score", str(valid_seen_gold), "--data", str(tiny_data), "--split", "valid_seen"])[0] == 0


@pytest.mark.parametrize("verb", [["score"], ["show", "--index", "0"]])
def test_a_split_flag_that_disagrees_with_the_file_exits_2(tiny_data: Path, valid_seen_gold: Path,
                                                           verb: list[str]) -> None:
    argv = ["segment", verb[0], str(valid_seen_gold), *verb[1:], "--data", str(tiny_data), "--split", "train"]
    rc, out, err = run_cli(argv)
    assert rc == 2 and out == ""
    assert_clean(rc, err, argv, only_line=True)  # one line, naming the file, its split and the flag's
    assert str(valid_seen_gold) in err and "'valid_seen'" in err and "--split is 'train'" in err


def test_an_old_file_without_a_header_still_works(tiny_data: Path, valid_seen_gold: Path, tmp_path: Path) -> None:
    segs = read_segmentations(valid_seen_gold)
    old_vs = tmp_path / "old_vs.jsonl"  # as `sl3 segment` wrote files before the header: records only
    old_vs.write_text("".join(json.dumps(s.to_json()) + "\n" for s in segs))
    rc, out, err = run_cli(["segment", "score", str(old_vs), "--data", str(tiny_data), "--split", "valid_seen",
                            "--json"])
    assert rc == 0 and json.loads(out)["accuracy"] == 1.0, err
    # without --split an old file is scored against train, as before: valid_seen's demos are not there
    rc, _, err = run_cli(["segment", "score", str(old_vs), "--data", str(tiny_data)])
    assert rc == 2 and "which split train does not have" in err
    rc, _, err = run_cli(["segment", "show", str(old_vs), "--index", "0", "--data", str(tiny_data)])
    assert rc == 2 and "not in split train" in err
    old_train = tmp_path / "old_train.jsonl"
    out_new = tmp_path / "train.jsonl"
    assert main(["segment", "--method", "gold", "--split", "train", "--data", str(tiny_data), "--out", str(out_new)]) == 0
    old_train.write_text("".join(json.dumps(s.to_json()) + "\n" for s in read_segmentations(out_new)))
    rc, out, err = run_cli(["segment", "score", str(old_train), "--data", str(tiny_data), "--json"])
    assert rc == 0 and json.loads(out)["split"] == "train" and "warning" not in err, err
    assert run_cli(["segment", "show", str(old_train), "--index", "0", "--data", str(tiny_data)])[0] == 0


def test_other_data_warns_and_a_copy_does_not(data_dir: Path, tiny_data: Path, valid_seen_gold: Path,
                                              tmp_path: Path) -> None:
    # a copy elsewhere, compressed again (other gzip bytes): the same trajectories, the same data id
    (tmp_path / "copy").mkdir()
    copy = data_subset(data_dir, tmp_path / "copy", {"valid_seen": 10}, copy=("constants.json",))
    assert split_digest(copy, "valid_seen") == split_digest(tiny_data, "valid_seen")
    rc, _, err = run_cli(["segment", "score", str(valid_seen_gold), "--data", str(copy)])
    assert rc == 0 and "warning" not in err, err
    # more trajectories than the file was made from: one warning line, and the command goes on
    (tmp_path / "more").mkdir()
    more = data_subset(data_dir, tmp_path / "more", {"valid_seen": 12}, copy=("constants.json",))
    rc, out, err = run_cli(["segment", "score", str(valid_seen_gold), "--data", str(more), "--json"])
    assert rc == 0 and json.loads(out)["accuracy"] == 1.0, err
    warnings = [ln for ln in err.splitlines() if ln.startswith("sl3: warning:")]
    assert len(warnings) == 1 and str(valid_seen_gold) in warnings[0] and str(tiny_data.resolve()) in warnings[0]
    assert split_digest(more, "valid_seen") in warnings[0]
