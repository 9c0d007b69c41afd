"""HMM first segmentation: deterministic under a seed, accurate on a small real subset."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from sl3.alfred.data import load_split
from sl3.segment.hmm import PAPER, HMMConfig, HMMSegmenter, encode, merge_short, symbol_table
from sl3.segment.metrics import boundaries_from_ids, segmentation_metrics


@pytest.fixture(scope="module")
def subset(data_dir: Path):
    trajs = load_split(data_dir, "train", limit=300).trajectories
    seqs = [[a.action for a in t.low_actions] for t in trajs]
    gold = [boundaries_from_ids([a.high_idx for a in t.low_actions]) for t in trajs]
    return seqs, gold


def test_symbols_and_merge_short() -> None:
    assert len(set(symbol_table("action").values())) == 12
    assert len(set(symbol_table("coarse").values())) == 8
    assert encode(["MoveAhead", "PickupObject"], "navint").tolist() == [0, 1]
    with pytest.raises(ValueError, match="unknown action"):
        encode(["Fly"], "action")
    assert merge_short([2, 3, 7], 10, 1) == [2, 3, 7]
    assert merge_short([2, 3, 7], 10, 2) == [2, 7]  # segment [2, 3) joins the next cut
    assert merge_short([1, 5], 6, 2) == [5] or merge_short([1, 5], 6, 2) == []
    assert all(b - a >= 3 for a, b in zip([0, *merge_short([1, 2, 6, 9], 10, 3)], [*merge_short([1, 2, 6, 9], 10, 3), 10]))


def test_deterministic_under_seed(subset) -> None:
    seqs, _ = subset
    cfg = dataclasses.replace(HMMConfig(), n_iter=10)
    a = HMMSegmenter(cfg).fit(seqs[:120]).segment_many(seqs[:120])
    b = HMMSegmenter(cfg).fit(seqs[:120]).segment_many(seqs[:120])
    assert a == b


def test_default_beats_paper_config_and_a_floor(subset) -> None:
    seqs, gold = subset
    ns = [len(s) for s in seqs]
    default = segmentation_metrics(HMMSegmenter(HMMConfig()).fit(seqs).segment_many(seqs), gold, ns)
    paper = segmentation_metrics(HMMSegmenter(PAPER).fit(seqs).segment_many(seqs), gold, ns)
    assert default["accuracy"] >= 0.85, default
    assert default["accuracy"] > paper["accuracy"]
    assert default["segment_count_error"] < 1.5
