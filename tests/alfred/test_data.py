"""Loaders: compact and official forms agree; every validation rule fires on a crafted bad record."""

from __future__ import annotations

import copy
import gzip
import itertools
import json
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sl3.alfred.data import load_layout, load_split
from sl3.alfred.official import convert, load_official
from sl3.alfred.records import trajectory_from_dict, trajectory_to_dict
from sl3.errors import DataError
from tests.conftest import write_split


def test_train_counts(train_full) -> None:
    assert len(train_full.trajectories) == 6574
    lengths = [len(t.low_actions) for t in train_full.trajectories]
    assert abs(sum(lengths) / len(lengths) - 49.8) < 0.05
    # the only problems in real train are the flagged annotations
    assert set(train_full.skipped) == {"annotation_step_count"}


def _raw_sample_count(data_dir: Path) -> int:
    """How many official `traj_data.json` files lie under the data directory's raw samples (counted on disk,
    independently of the loader)."""
    return sum(1 for _ in (data_dir / "raw_samples").glob("json_2.1.0/train/*/*/traj_data.json"))


def test_compact_and_official_agree(data_dir: Path) -> None:
    """The fixture's two official raw samples load to exactly the records its compact train split holds for them
    (the fixture keeps their compact form on purpose)."""
    official = load_official(data_dir / "raw_samples", "train")
    assert len(official.trajectories) == _raw_sample_count(data_dir) == 2
    by_id = {t.task_id: t for t in load_split(data_dir, "train").trajectories}
    for t in official.trajectories:
        assert t == by_id[t.task_id]
    assert len({t.task_type for t in official.trajectories}) == 2


def test_compact_and_official_agree_on_the_full_splits(full_data: Path, train_full) -> None:
    """The full data's seven raw samples, one per task type, equal their records in the full compact train."""
    official = load_official(full_data / "raw_samples", "train")
    assert len(official.trajectories) == 7
    by_id = {t.task_id: t for t in train_full.trajectories}
    for t in official.trajectories:
        assert t == by_id[t.task_id]
    assert len({t.task_type for t in official.trajectories}) == 7


def _check_convert_round_trip(data_dir: Path, out: Path) -> int:
    """Converting the official raw samples writes one compact record per `traj_data.json`, and the written split
    loads back to exactly what the official loader reads; returns how many were converted."""
    counts = convert(data_dir / "raw_samples", out, layouts_from=None)
    assert counts == {"train": _raw_sample_count(data_dir)}
    again = load_split(out, "train")
    official = load_official(data_dir / "raw_samples", "train")
    assert again.trajectories == official.trajectories
    return counts["train"]


def test_convert_round_trip(data_dir: Path, tmp_path: Path) -> None:
    """The round trip on the fixture's two raw samples."""
    assert _check_convert_round_trip(data_dir, tmp_path / "out") == 2


def test_convert_round_trip_on_the_full_raw_samples(full_data: Path, tmp_path: Path) -> None:
    """The round trip on the full data's seven raw samples (all seven task types)."""
    assert _check_convert_round_trip(full_data, tmp_path / "out") == 7


def test_record_dict_round_trip(train_lines: list[str]) -> None:
    for line in train_lines[:10]:
        t = trajectory_from_dict(json.loads(line))
        assert trajectory_from_dict(trajectory_to_dict(t)) == t


def test_records_are_immutable(train_lines: list[str]) -> None:
    t = trajectory_from_dict(json.loads(train_lines[0]))
    with pytest.raises(AttributeError):
        t.task_id = "x"  # type: ignore[misc]
    with pytest.raises(TypeError):
        t.high_pddl[0].planner_action["action"] = "x"  # type: ignore[index]


def _mutations() -> dict[str, callable]:
    def unknown_action(d):
        d["low_actions"][0]["action"] = "Teleport"

    def missing_object(d):
        a = next(a for a in d["low_actions"] if "objectId" in a)
        del a["objectId"]

    def missing_recep(d):
        a = next(a for a in d["low_actions"] if a["action"] == "PutObject")
        del a["receptacleObjectId"]

    def non_monotonic(d):
        d["low_actions"][-1]["high_idx"] = 0

    def coverage(d):
        k = max(a["high_idx"] for a in d["low_actions"])
        for a in d["low_actions"]:
            if a["high_idx"] == k:
                a["high_idx"] = k - 1

    def bad_shape(d):
        del d["scene"]

    def unknown_subgoal(d):
        d["high_pddl"][0]["action"] = "Fly"

    def no_actions(d):
        d["low_actions"] = []

    def no_anns(d):
        d["anns"] = []

    return {
        "unknown_action": unknown_action,
        "missing_object_id": missing_object,
        "missing_receptacle_id": missing_recep,
        "high_idx_not_monotonic": non_monotonic,
        "high_idx_coverage": coverage,
        "bad_shape": bad_shape,
        "unknown_subgoal": unknown_subgoal,
        "no_actions": no_actions,
        "no_annotations": no_anns,
    }


@pytest.mark.parametrize("rule", sorted(_mutations()))
def test_each_rule_skips_and_strict_stops(rule: str, train_lines: list[str], tmp_path: Path) -> None:
    good = [json.loads(x) for x in train_lines[:5]]
    pool = [json.loads(x) for x in train_lines]
    bad = copy.deepcopy(next(g for g in pool if any(a["action"] == "PutObject" for a in g["low_actions"])))
    _mutations()[rule](bad)
    d = write_split(tmp_path, "train", good + [bad])
    res = load_split(d, "train")
    assert len(res.trajectories) == 5
    assert res.skipped == {rule: 1}
    msg = str(res.problems[0])
    assert "train.jsonl.gz:6" in msg and rule in msg and bad["task_id"] in msg
    with pytest.raises(DataError, match=rule):
        load_split(d, "train", strict=True)


def test_annotation_step_count_flagged(train_lines: list[str], tmp_path: Path) -> None:
    obj = json.loads(train_lines[0])
    obj["anns"][1]["high_descs"] = obj["anns"][1]["high_descs"][:-1]
    res = load_split(write_split(tmp_path, "train", [obj]), "train")
    assert len(res.trajectories) == 1  # the record stays; the pair is flagged
    assert res.skipped == {"annotation_step_count": 1}
    assert res.flagged_annotations == {(obj["task_id"], 1)}


def test_invalid_json_line(train_lines: list[str], tmp_path: Path) -> None:
    d = write_split(tmp_path, "train", [train_lines[0], "{not json\n", train_lines[1]])
    res = load_split(d, "train")
    assert len(res.trajectories) == 2 and res.skipped == {"invalid_json": 1}
    assert "train.jsonl.gz:2" in str(res.problems[0])


def test_truncated_gzip_empty_and_missing(train_lines: list[str], tmp_path: Path) -> None:
    d = write_split(tmp_path / "a", "train", train_lines[:20])
    raw = (d / "train.jsonl.gz").read_bytes()
    (d / "train.jsonl.gz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(DataError, match="truncated gzip"):
        load_split(d, "train")
    e = tmp_path / "e"
    e.mkdir()
    with gzip.open(e / "train.jsonl.gz", "wt"):
        pass
    with pytest.raises(DataError, match="empty file"):
        load_split(e, "train")
    with pytest.raises(DataError, match="split 'valid_seen' not found"):
        load_split(e, "valid_seen")
    (e / "junk.jsonl.gz").write_bytes(b"not gzip at all")
    with pytest.raises(DataError, match="not a readable gzip"):
        load_split(e, "junk")


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.integers(min_value=0, max_value=6), min_size=1, max_size=30))
def test_high_idx_rule_property(train_lines: list[str], seq: list[int]) -> None:
    """A high_idx sequence is accepted iff it starts at 0, steps by 0 or 1 and covers 0..K-1."""
    from sl3.alfred.validate import check_trajectory

    obj = json.loads(train_lines[0])
    k = sum(1 for h in obj["high_pddl"] if h["action"] != "NoOp")
    obj["low_actions"] = [{"high_idx": h, "action": "MoveAhead"} for h in seq]
    t = trajectory_from_dict(obj)
    rules = {p.rule for p in check_trajectory(t, "x")}
    ok_steps = seq[0] == 0 and all(b - a in (0, 1) for a, b in itertools.pairwise(seq))
    covers = set(seq) == set(range(k))
    assert ("high_idx_not_monotonic" not in rules) == ok_steps
    assert ("high_idx_coverage" not in rules) == covers


def test_layout(data_dir: Path) -> None:
    """A kitchen's layout loads (navigable 2-d points, its objects, 4-number openable boxes); an unknown floor
    plan is a DataError naming it."""
    lay = load_layout(data_dir, "FloorPlan1")  # a kitchen the fixture has: its objects include a fridge
    assert lay.navigable.shape[1] == 2 and len(lay.navigable) > 50
    assert "Fridge" in lay.objects
    assert all(len(v) == 4 for v in lay.openable.values())
    with pytest.raises(DataError, match="FloorPlan9999"):
        load_layout(data_dir, "FloorPlan9999")
