"""The pieces of Algorithm 1 (sl3.train.sl3) checked apart: the first segmentation's adjustment of HMM
boundaries to a given number of segments, q's greedy labelling, and q's label quality against the held-back
descriptions (overlap matching, exact and skill agreement)."""

from __future__ import annotations

import torch
from hypothesis import given
from hypothesis import strategies as st

from sl3.interface import ActionSpec, Demonstration
from sl3.models.config import BackboneConfig, ProposalConfig
from sl3.models.proposal import Proposal
from sl3.segmentation.io import Segmentation
from sl3.train.rundir import PhaseProgress, fingerprint
from sl3.train.sl3 import adjust_to_count, gold_description_of, label_quality, label_segments, normalise

from ..models.conftest import LANG, SPECS


@given(st.integers(min_value=1, max_value=60).flatmap(
    lambda n: st.tuples(st.just(n), st.sets(st.integers(1, max(1, n - 1)), max_size=n),
                        st.integers(min_value=1, max_value=n))))
def test_adjust_to_count(args: tuple[int, set[int], int]) -> None:
    n, b, k = args
    b = {x for x in b if 0 < x < n}
    out = adjust_to_count(sorted(b), n, k)
    assert len(out) == k - 1
    assert out == sorted(set(out)) and all(0 < x < n for x in out)
    if len(b) >= k - 1:
        assert set(out) <= b  # only merges: no new boundary invented
    else:
        assert b <= set(out)  # only splits: every HMM boundary kept


def test_adjust_examples() -> None:
    assert adjust_to_count([2, 3, 10], 12, 3) == [3, 10]  # the 1-action segment merges first
    assert adjust_to_count([], 10, 2) == [5]
    assert adjust_to_count([4], 8, 1) == []


def _q() -> Proposal:
    torch.manual_seed(0)
    return Proposal(ProposalConfig(backbone=BackboneConfig(d_model=32, n_heads=2, d_ff=64)),
                    texts=["go to the fridge", "open the fridge", "pick up the apple"], specs=SPECS,
                    language=LANG).eval()


def test_greedy_labelling_is_q_propose():
    q = _q()
    items = [("put an apple away", tuple(SPECS[:2]), None, "e", 0, None),
             ("put an apple away", tuple(SPECS[2:3]), tuple(SPECS[3:4]), "e", 2, None)]
    got = label_segments(q, items, batch=1, show=False)
    assert got == q.propose([i[0] for i in items], [list(i[1]) for i in items],
                            [None if i[2] is None else list(i[2]) for i in items])


def test_labels_batched_by_length_are_those_of_one_item_at_a_time_in_item_order():
    q = _q()
    lengths = [(3, None), (1, 2), (4, 1), (1, None), (2, 3), (3, 2), (1, 1)]
    items = [("put an apple away", tuple(SPECS[:n]), None if m is None else tuple(SPECS[-m:]), "e", i, None)
             for i, (n, m) in enumerate(lengths)]
    alone = [label_segments(q, [it], batch=1, show=False)[0] for it in items]
    assert label_segments(q, items, batch=3, show=False) == alone
    assert len({len(it[1]) for it in items}) > 2  # batches of mixed lengths, regrouped


def test_labelling_reuses_the_batches_a_killed_attempt_recorded(tmp_path):
    q = _q()
    items = [("put an apple away", tuple(SPECS[:2]), None, "e", 0, None),
             ("put an apple away", tuple(SPECS[2:3]), tuple(SPECS[3:4]), "e", 2, None)]
    fp = fingerprint(["labels"])
    with PhaseProgress(tmp_path, "labels", 0, fp) as prog:
        prog.record("1", ["recorded before the kill"])
    with PhaseProgress(tmp_path, "labels", 0, fp) as prog:
        got = label_segments(q, items, batch=1, show=False, progress_record=prog)
    assert got[1] == "recorded before the kill" and got[0] == label_segments(q, items[:1], batch=1, show=False)[0]


def _demo() -> Demonstration:
    acts = tuple(ActionSpec("MoveAhead") for _ in range(6))
    return Demonstration("d0", "e0", "g", "goal", ("Go to the sink.", "Pick up the cup.", "Walk to the table."),
                         acts, (0, 0, 1, 1, 1, 2))


def _skill(text: str):
    t = normalise(text)
    kind = "goto" if t.startswith(("go", "walk")) else "pickup" if t.startswith("pick") else None
    obj = next((w for w in ("sink", "cup", "table") if w in t), None)
    return None if kind is None else (kind, obj)


def test_the_gold_segment_overlapping_most_gives_the_description():
    d = _demo()
    assert gold_description_of(d, 0, 3) == "Go to the sink."  # 2 actions of segment 0, 1 of segment 1
    assert gold_description_of(d, 1, 5) == "Pick up the cup."
    assert gold_description_of(d, 5, 6) == "Walk to the table."


def test_exact_and_skill_agreement_counted_per_labelled_segment():
    d = _demo()
    seg = Segmentation("d0", 6, (2, 5), ("go to the SINK", "pick up the mug", "go to the table"), "dp")
    q = label_quality([d], {"d0": seg}, _skill)
    assert q["segments"] == 3
    assert q["exact"] == round(1 / 3, 4)  # only the first, up to case and punctuation
    assert q["skill"] == round(2 / 3, 4)  # the mug is not the cup; "go" and "walk" are the same kind
    assert q["kind"] == 1.0 and q["object"] == round(2 / 3, 4) and q["parsed"] == 1.0
    assert q["by_kind"] == {"goto": {"segments": 2, "kind": 1.0, "object": 1.0},
                            "pickup": {"segments": 1, "kind": 1.0, "object": 0.0}}
    no_skill = label_quality([d], {"d0": seg})
    assert set(no_skill) == {"segments", "exact"}


def test_unlabelled_or_missing_segmentations_are_not_counted():
    d = _demo()
    assert label_quality([d], {})["segments"] == 0
    assert label_quality([d], {"d0": Segmentation("d0", 6, (2, 5), None, "hmm")})["exact"] is None


def test_a_runs_segmentations_record_the_train_split_and_its_data(tiny_run, small_data):
    from sl3.alfred.data import split_digest
    from sl3.segmentation.io import read_header, read_segmentations

    files = sorted((tiny_run / "segmentations").glob("*.jsonl"))
    assert [f.name for f in files] == ["it1.jsonl", "it1.segment.jsonl"]
    for f in files:
        header = read_header(f)
        assert header is not None and header.split == "train" and header.data is not None
        assert header.data.path == str(small_data.resolve()) and header.data.id == split_digest(small_data, "train")
        assert len(read_segmentations(f)) == 12  # every demonstration of the run, train and dev groups
