"""Labelling unannotated segments: q's n-best list, and reranking its candidates with pi_E."""

from __future__ import annotations

import torch

from sl3.models.config import BackboneConfig, ProposalConfig
from sl3.models.proposal import Proposal
from sl3.train.labelling import _rerank, label_segments

from ..models.conftest import LANG, SPECS


def _q() -> Proposal:
    torch.manual_seed(0)
    return Proposal(ProposalConfig(backbone=BackboneConfig(d_model=32, n_heads=2, d_ff=64)),
                    texts=["go to the fridge", "open the fridge", "pick up the apple"], specs=SPECS,
                    language=LANG).eval()


def test_nbest_is_sorted_distinct_and_led_by_the_beam_argmax():
    q = _q()
    goals, segs, nxts = ["put an apple away"] * 2, [SPECS[:2], SPECS[2:4]], [SPECS[4:5], None]
    nbest = q.propose_nbest(goals, segs, nxts, beam_size=3)
    assert len(nbest) == 2
    for cands, best in zip(nbest, q.propose(goals, segs, nxts, beam_size=3)):
        assert 1 <= len(cands) <= 3
        scores = [s for _, s in cands]
        assert scores == sorted(scores, reverse=True)
        assert len({t for t, _ in cands}) == len(cands)
        assert cands[0][0] == best


class _Executor:
    """log pi_E: 0 for the text "open the fridge", -10 otherwise."""

    def log_likelihood(self, texts, actions, observations):
        return torch.tensor([0.0 if t == "open the fridge" else -10.0 for t in texts])


class _Store:
    def segment(self, episode_id, start, n):
        return None


def test_rerank_takes_the_best_sum_of_q_and_pi_e():
    chunk = [("g", tuple(SPECS[:1]), None, "e", 0, None), ("g", tuple(SPECS[1:2]), None, "e", 1, None)]
    cands = [[("go to the fridge", -1.0), ("open the fridge", -3.0)],  # -11 vs -3: pi_E overturns q
             [("pick up the apple", -0.5), ("go to the fridge", -0.7)]]  # -10.5 vs -10.7: q's order kept
    assert _rerank(_Executor(), _Store(), chunk, cands) == ["open the fridge", "pick up the apple"]


def test_greedy_labelling_is_q_propose():
    q = _q()
    items = [("put an apple away", tuple(SPECS[:2]), None, "e", 0, None),
             ("put an apple away", tuple(SPECS[2:3]), tuple(SPECS[3:4]), "e", 2, None)]
    got = label_segments(q, items, batch=1, show=False)
    assert got == q.propose([i[0] for i in items], [list(i[1]) for i in items],
                            [None if i[2] is None else list(i[2]) for i in items])
