"""The segmentations file: exact round trip, the header (split and data) and a file without one, and one
clear error per broken rule."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sl3.errors import DataError
from sl3.segmentation.io import (
    DEFAULT_SPLIT,
    DataSource,
    Segmentation,
    SegmentationsHeader,
    read_header,
    read_segmentations,
    write_segmentations,
)

SEGS = [
    Segmentation("t1:0", 7, (2, 5), ("Go to the sink", "pick up", "Go to the fridge"), "gold"),
    Segmentation("t1:1", 7, (3,), None, "hmm"),
    Segmentation("t2:0", 1, (), None, "dp"),
]


@pytest.mark.parametrize("name", ["segs.jsonl", "segs.jsonl.gz"])
def test_round_trip(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    assert write_segmentations(path, SEGS) == 3
    assert read_segmentations(path) == SEGS
    assert SEGS[0].segments() == [(0, 2), (2, 5), (5, 7)] and SEGS[2].num_segments == 1


GOOD = {"demo_id": "a:0", "n_actions": 5, "boundaries": [2], "labels": None, "method": "hmm"}


@pytest.mark.parametrize(
    "change, rule",
    [
        ("not json", "not valid JSON"),
        ([1, 2], "JSON object"),
        ({"boundaries": None}, "list of integers"),
        ({"boundaries": [0]}, "0 < i < n_actions"),
        ({"boundaries": [5]}, "0 < i < n_actions"),
        ({"boundaries": [3, 2]}, "strictly increasing"),
        ({"n_actions": 0}, "n_actions must be an integer >= 1"),
        ({"n_actions": True}, "n_actions must be an integer >= 1"),
        ({"labels": ["only one"]}, "one string per segment"),
        ({"method": "magic"}, "method must be one of"),
        ({"demo_id": ""}, "demo_id"),
        ({"extra": 1}, "unknown key"),
        ("missing", "missing key"),
    ],
)
def test_bad_line_names_file_line_and_rule(tmp_path: Path, change: object, rule: str) -> None:
    if change == "not json":
        bad = "{not json"
    elif change == "missing":
        bad = json.dumps({k: v for k, v in GOOD.items() if k != "method"})
    elif isinstance(change, dict):
        bad = json.dumps({**GOOD, **change})
    else:
        bad = json.dumps(change)
    path = tmp_path / "bad.jsonl"
    path.write_text(json.dumps(GOOD) + "\n\n" + bad + "\n")
    with pytest.raises(DataError, match=rule) as exc:
        read_segmentations(path)
    assert f"{path}:3:" in str(exc.value)


def test_duplicate_and_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "dup.jsonl"
    path.write_text(json.dumps(GOOD) + "\n" + json.dumps(GOOD) + "\n")
    with pytest.raises(DataError, match=r"dup.jsonl:2: duplicate demo_id 'a:0' \(first on line 1\)"):
        read_segmentations(path)
    with pytest.raises(DataError, match="no such segmentations file"):
        read_segmentations(tmp_path / "none.jsonl")
    with pytest.raises(ValueError, match="strictly increasing"):
        write_segmentations(tmp_path / "w.jsonl", [Segmentation("x", 5, (3, 2), None, "hmm")])
    assert not (tmp_path / "w.jsonl").exists()


def test_a_record_round_trips_and_a_bad_one_names_its_rule() -> None:
    from sl3.segmentation.io import segmentation_from_json

    seg = Segmentation("d", 6, (2, 4), ("a", "b", "c"), "dp")
    assert segmentation_from_json(seg.to_json()) == seg
    with pytest.raises(ValueError, match="boundaries must be strictly increasing"):
        segmentation_from_json({**seg.to_json(), "boundaries": [4, 2]})


HEADER = SegmentationsHeader("valid_seen", DataSource("/data/alfred", "0123456789abcdef"))


@pytest.mark.parametrize("name", ["segs.jsonl", "segs.jsonl.gz"])
def test_the_header_records_split_and_data_and_readers_skip_it(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    assert write_segmentations(path, SEGS, HEADER) == 3
    assert read_header(path) == HEADER
    assert read_segmentations(path) == SEGS  # the records alone, as every reader of records wants them
    if name.endswith(".jsonl"):
        first = json.loads(path.read_text().splitlines()[0])
        assert first == {"sl3_segmentation": 1, "split": "valid_seen",
                         "data": {"path": "/data/alfred", "id": "0123456789abcdef"}}
    no_data = tmp_path / f"nodata.{name}"
    write_segmentations(no_data, SEGS, SegmentationsHeader("train"))  # a domain that names no digest
    assert read_header(no_data) == SegmentationsHeader("train", None)


def test_a_file_without_a_header_reads_as_before(tmp_path: Path) -> None:
    path = tmp_path / "old.jsonl"
    path.write_text("\n".join(json.dumps(s.to_json()) for s in SEGS) + "\n")  # written before the header
    assert read_header(path) is None and read_segmentations(path) == SEGS
    assert DEFAULT_SPLIT == "train"
    write_segmentations(tmp_path / "w.jsonl", SEGS)  # no header given: none written
    assert read_header(tmp_path / "w.jsonl") is None
    assert (tmp_path / "w.jsonl").read_text() == path.read_text()
    with pytest.raises(DataError, match="no such segmentations file"):
        read_header(tmp_path / "none.jsonl")
    (tmp_path / "empty.jsonl").write_text("\n")
    assert read_header(tmp_path / "empty.jsonl") is None and read_segmentations(tmp_path / "empty.jsonl") == []


@pytest.mark.parametrize(
    "change, rule",
    [
        ({"sl3_segmentation": 2}, "format version 2 is newer than this sl3 reads"),
        ({"sl3_segmentation": "1"}, "must be the format version 1"),
        ({"sl3_segmentation": True}, "must be the format version 1"),
        ({"split": ""}, '"split" must be a non-empty string'),
        ({"split": None}, '"split" must be a non-empty string'),
        ({"data": {"path": "/x"}}, '"data" must be null or'),
        ({"data": {"path": "/x", "id": 3}}, "non-empty string \"id\""),
        ({"data": "somewhere"}, '"data" must be null or'),
        ({"extra": 1}, "header: unknown key"),
    ],
)
def test_a_bad_header_names_file_line_and_rule(tmp_path: Path, change: dict, rule: str) -> None:
    path = tmp_path / "bad.jsonl"
    path.write_text("\n" + json.dumps({**HEADER.to_json(), **change}) + "\n" + json.dumps(GOOD) + "\n")
    for read in (read_header, read_segmentations):
        with pytest.raises(DataError, match=rule) as exc:
            read(path)
        assert f"{path}:2:" in str(exc.value)


def test_a_header_after_the_first_line_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "late.jsonl"
    path.write_text(json.dumps(GOOD) + "\n" + json.dumps(HEADER.to_json()) + "\n")
    assert read_header(path) is None  # the first line is a record: a file without a header
    with pytest.raises(DataError, match=r"late.jsonl:2: a header line .* may only be the first line"):
        read_segmentations(path)
    with pytest.raises(ValueError, match="split"):
        write_segmentations(tmp_path / "w.jsonl", SEGS, SegmentationsHeader(""))
    assert not (tmp_path / "w.jsonl").exists()
