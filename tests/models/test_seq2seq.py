"""Shared text-to-text machinery: generation scores, beam vs greedy, controller plan decoding paths."""

from __future__ import annotations

import pytest
import torch

from sl3.models.config import BackboneConfig, ControllerConfig, ProposalConfig
from sl3.models.controller import Controller
from sl3.models.proposal import Proposal

from .conftest import LANG, SPECS

BB = BackboneConfig(d_model=32, n_heads=2, d_ff=64)
TEXTS = ["put a clean mug on the table", "Go to the sink", "wash the mug", "Find the mug"]


def test_generation_scores_match_teacher_forcing_and_beam_not_worse():
    torch.manual_seed(0)
    q = Proposal(ProposalConfig(backbone=BB, max_target_len=8), texts=TEXTS, specs=SPECS, language=LANG).eval()
    srcs = [q.source(TEXTS[0], SPECS[:3], SPECS[3:5]), q.source(TEXTS[1], SPECS[5:6], None)]
    greedy = q.generate_with_scores(srcs)
    beam = q.generate_with_scores(srcs, beam_size=4)
    with torch.no_grad():
        mem = q.encode_sources(srcs)
        ids = q.generate_ids(mem, 1, 8)
        lp, _ = q.token_log_probs_ids(srcs, [i for i, _ in ids])
    for (_, score), (_, gscore), row in zip(greedy, ids, lp, strict=True):
        assert abs(score - gscore) < 1e-6 and abs(float(row.sum()) - gscore) < 1e-4
    for (_, g), (_, b) in zip(greedy, beam, strict=True):
        assert b >= g - 1e-5


def test_controller_log_likelihood_sums_steps():
    torch.manual_seed(1)
    c = Controller(ControllerConfig(backbone=BB, max_target_len=6, max_plan_len=3), texts=TEXTS).eval()
    plan = ["Go to the sink", "wash the mug"]
    with torch.no_grad():
        ll = c.log_likelihood([TEXTS[0]], [plan])
        lp, mask = c.token_log_probs_ids([TEXTS[0]], [c.plan_ids(plan)])
    n = [len(c.description_ids(d)) for d in plan]
    assert int(mask.sum()) == sum(n) + 1  # each step closed by <sep>, then <eos> ends the plan
    torch.testing.assert_close(ll[0], lp[0].sum())


def test_proposal_source_says_what_the_agent_sees_only_when_its_config_reads_views():
    bb = BackboneConfig(d_model=16, n_heads=2, d_ff=32)
    plain = Proposal(ProposalConfig(backbone=bb), texts=["go to the fridge"], specs=SPECS, language=LANG)
    seeing = Proposal(ProposalConfig(backbone=bb, view=True), texts=["go to the fridge"], specs=SPECS,
                      language=LANG)
    src = plain.source("chill an apple", SPECS[:2], None)
    assert "sees:" not in src
    assert seeing.source("chill an apple", SPECS[:2], None, "fridge, apple") == f"{src} sees: fridge, apple"
    with pytest.raises(ValueError, match="view"):
        plain.source("chill an apple", SPECS[:2], None, "fridge")
    # a segment whose view is not shown (model.q_view_segments=navigation) reads as a plain q's source
    assert seeing.source("chill an apple", SPECS[:2], None, None) == src
    # the view's words are in the tiny vocabulary: nothing of it is read as unknown
    ids = seeing.tokenizer.encode_source(seeing.source("go to the fridge", SPECS[:1], None, "nothing, fridge"), 64)
    assert seeing.tokenizer.unk_id not in ids
