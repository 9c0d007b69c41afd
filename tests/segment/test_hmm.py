"""HMM first segmentation: deterministic under a seed, accurate on a small real subset."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from sl3.alfred.data import load_split
from sl3.domains.alfred_language import AlfredLanguage
from sl3.segment.hmm import PAPER, ActionKinds, HMMConfig, HMMSegmenter, encode, merge_short, symbol_table
from sl3.segment.metrics import boundaries_from_ids, segmentation_metrics

KINDS = ActionKinds.of(AlfredLanguage())


@pytest.fixture(scope="module")
def subset(data_dir: Path):
    trajs = load_split(data_dir, "train", limit=300).trajectories
    seqs = [[a.action for a in t.low_actions] for t in trajs]
    gold = [boundaries_from_ids([a.high_idx for a in t.low_actions]) for t in trajs]
    return seqs, gold


def test_symbols_and_merge_short() -> None:
    assert len(set(symbol_table("action", KINDS).values())) == 12
    assert len(set(symbol_table("coarse", KINDS).values())) == 8
    assert encode(["MoveAhead", "PickupObject"], "navint", KINDS).tolist() == [0, 1]
    with pytest.raises(ValueError, match="unknown action"):
        encode(["Fly"], "action", KINDS)
    assert merge_short([2, 3, 7], 10, 1) == [2, 3, 7]
    assert merge_short([2, 3, 7], 10, 2) == [2, 7]  # segment [2, 3) joins the next cut
    assert merge_short([1, 5], 6, 2) == [5] or merge_short([1, 5], 6, 2) == []
    assert all(b - a >= 3 for a, b in zip([0, *merge_short([1, 2, 6, 9], 10, 3)], [*merge_short([1, 2, 6, 9], 10, 3), 10]))


def test_deterministic_under_seed(subset) -> None:
    seqs, _ = subset
    cfg = dataclasses.replace(HMMConfig(), n_iter=10)
    a = HMMSegmenter(cfg, kinds=KINDS).fit(seqs[:120]).segment_many(seqs[:120])
    b = HMMSegmenter(cfg, kinds=KINDS).fit(seqs[:120]).segment_many(seqs[:120])
    assert a == b


def test_default_beats_paper_config_and_a_floor(subset) -> None:
    seqs, gold = subset
    ns = [len(s) for s in seqs]
    default = segmentation_metrics(HMMSegmenter(HMMConfig(), kinds=KINDS).fit(seqs).segment_many(seqs), gold, ns)
    paper = segmentation_metrics(HMMSegmenter(PAPER, kinds=KINDS).fit(seqs).segment_many(seqs), gold, ns)
    assert default["accuracy"] >= 0.85, default
    assert default["accuracy"] > paper["accuracy"]
    assert default["segment_count_error"] < 1.5


def test_any_domain_kinds_cut_where_kind_changes() -> None:
    # a made-up domain: two moves, two interactions; symbol ids follow ActionKinds' order
    kinds = ActionKinds(navigation=("Left", "Right"), interaction=("Grab", "Drop"))
    assert symbol_table("action", kinds) == {"Left": 0, "Right": 1, "Grab": 2, "Drop": 3}
    assert symbol_table("coarse", kinds) == {"Left": 0, "Right": 0, "Grab": 1, "Drop": 2}
    seqs = [["Left"] * (2 + i % 3) + ["Grab"] + ["Right"] * (1 + i % 4) + ["Drop"] for i in range(40)]
    cfg = HMMConfig(n_states=2, interaction_states=1, n_init=1, seed=0)
    got = HMMSegmenter(cfg, kinds=kinds).fit(seqs).segment_many(seqs)
    want = [[len(s) - 2 - (1 + i % 4), len(s) - 1 - (1 + i % 4), len(s) - 1] for i, s in enumerate(seqs)]
    assert got == want
    with pytest.raises(ValueError, match="both navigation and interaction"):
        ActionKinds(navigation=("Left",), interaction=("Left",))
