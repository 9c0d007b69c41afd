"""Executor: DP segment scores vs one step at a time, incremental vs full decoding, action codecs."""

from __future__ import annotations

import itertools

import pytest
import torch

from sl3.alfred.language import OBJECT_CLASSES
from sl3.interface import ActionSpec, Observations
from sl3.models.actions import ActionVocab, CompactActionCodec, TextActionCodec, step_text
from sl3.models.backbones import build_tokenizer
from sl3.models.config import BackboneConfig, ExecutorConfig
from sl3.models.executor import Executor

from .conftest import LANG, MATCH_LANG, OBS_DIM, SPECS, STATE_DIM, random_actions, synthetic_obs

DESCS = ["Go to the fridge", "pick up the apple and put it away"]


def _executor(mode: str, kind: str, t5_dir, goal: str = "") -> Executor:
    """``goal``: "" or "match" (goal match)."""
    bb = BackboneConfig(kind=f"hf:{t5_dir}") if kind == "t5" else BackboneConfig(d_model=32, n_heads=2, d_ff=64)
    torch.manual_seed(0)
    cfg = ExecutorConfig(backbone=bb, action_mode=mode, obs_dim=OBS_DIM, state_dim=STATE_DIM,
                         goal_match=goal == "match")
    return Executor(cfg, texts=DESCS, specs=SPECS, language=MATCH_LANG if cfg.goal_match else LANG).eval()


def _at(obs, t):
    f, m, s = obs
    t = min(t, f.shape[0] - 1)
    return f[t], m[t], s[t]


# goal match: the observation embeddings depend on the description, in the DP's batched scores as in acting
WITH_GOAL = [(m, k, "") for m in ("compact", "text") for k in ("tiny", "t5")] + [
    ("compact", "tiny", "match"), ("text", "t5", "match")]


@pytest.mark.parametrize("mode,kind,goal", WITH_GOAL)
def test_segment_scores_equal_one_step_at_a_time(mode, kind, goal, t5_dir):
    ex = _executor(mode, kind, t5_dir, goal)
    n, big_l = 5, 3
    acts = random_actions(n, 1)
    obs = synthetic_obs(n + 1, 2)
    s = ex.score_segments(DESCS, acts, obs, max_len=big_l)
    assert s.shape == (n, big_l, len(DESCS))
    for k in range(n):
        for j, desc in enumerate(DESCS):
            state = ex.start(desc)
            total = 0.0
            for l_ in range(big_l):
                if k + l_ + 1 > n:
                    assert s[k, l_, j] == float("-inf")
                    continue
                lp, state = ex.force(state, *_at(obs, k + l_), acts[k + l_])
                total += lp
                # the segment (k, k+l+1] ends here: STOP is scored on a replay (states are single use)
                ref = total + _stop_after(ex, desc, acts[k : k + l_ + 1], obs, k)
                assert abs(float(s[k, l_, j]) - ref) < 1e-4, (k, l_, j)
                stop_lp, _ = ex.force(ex.fork(state), *_at(obs, k + l_ + 1), None)  # same, from a fork
                assert abs(float(s[k, l_, j]) - (total + stop_lp)) < 1e-4, (k, l_, j)
    chunked = ex.score_segments(DESCS, acts, obs, max_len=big_l, max_tokens=8)
    torch.testing.assert_close(chunked, s, atol=1e-5, rtol=1e-5)
    ll = ex.log_likelihood([DESCS[1]], [acts[1:4]], [Observations.coerce(obs).segment(1, 3)])
    assert abs(float(ll[0].detach()) - float(s[1, 2, 1])) < 1e-4


def _stop_after(ex: Executor, desc, seg, obs, k) -> float:
    """log pi_E(STOP | seg, tau): replay the segment one step at a time, then force STOP."""
    state = ex.start(desc)
    for t, a in enumerate(seg):
        _, state = ex.force(state, *_at(obs, k + t), a)
    lp, _ = ex.force(state, *_at(obs, k + len(seg)), None)
    return lp


@pytest.mark.parametrize("mode,kind,goal", WITH_GOAL)
def test_incremental_step_equals_full_decoding(mode, kind, goal, t5_dir):
    ex = _executor(mode, kind, t5_dir, goal)
    obs = synthetic_obs(6, 3)
    state = ex.start(DESCS[0])
    outs = []
    for t in range(4):
        out, state = ex.step(state, *_at(obs, t))
        outs.append(out)
        if out.stop:
            break
    steps = [o.tokens for o in outs if not o.stop]
    memory = ex.encode_descriptions(DESCS[:1])
    emb = ex.embed_observations(Observations.coerce(obs).select(torch.arange(len(steps) + 1)), ex.goal_queries(memory))
    with torch.no_grad():
        logits, _, _, starts = ex.decode_windows(memory, [steps], [emb])
    logp = torch.log_softmax(logits[0], dim=-1)
    for i, o in enumerate(outs):
        torch.testing.assert_close(o.log_probs, logp[starts[0][i]], atol=1e-5, rtol=1e-4)
        full_tokens = tuple(
            int(logp[starts[0][i] + p].masked_fill(_banned(ex, logp.shape[-1]), -1e9).argmax())
            for p in range(len(o.tokens))
        )
        assert full_tokens == o.tokens
        ref = sum(float(logp[starts[0][i] + p, tok]) for p, tok in enumerate(o.tokens))
        assert abs(o.log_prob - ref) < 1e-4


def _banned(ex, v):
    m = torch.zeros(v, dtype=torch.bool)
    m[list(ex.codec.never_predict)] = True
    return m


@pytest.mark.parametrize("mode", ["compact", "text"])
def test_candidate_log_probs_match_step_distribution(mode, t5_dir):
    ex = _executor(mode, "tiny", t5_dir)
    obs = synthetic_obs(2, 5)
    state = ex.start(DESCS[1])
    cands = [None, SPECS[0], SPECS[7]]
    lp = ex.candidate_log_probs(state, *_at(obs, 0), cands)
    out, _ = ex.step(state, *_at(obs, 0))
    assert abs(float(lp[0]) - float(out.log_probs[ex.codec.stop_id])) < 1e-5
    if mode == "compact":
        ids = [ex.codec.step_tokens(c)[0] for c in cands[1:]]
        torch.testing.assert_close(lp[1:], out.log_probs[ids], atol=1e-5, rtol=1e-5)
    assert bool((lp < 0).all())


def test_tiny_text_executor_can_write_any_action(t5_dir):
    ex = _executor("text", "tiny", t5_dir)  # built with 14 specs only
    for s in ALL_SPECS:
        assert ex.codec.parse(ex.codec.step_tokens(s)) == s


def test_decode_segment_stops_and_parses(t5_dir):
    ex = _executor("compact", "tiny", t5_dir)
    out = ex.decode_segment(DESCS[0], synthetic_obs(3, 4), max_steps=6)
    assert len(out) <= 6 and all(a is None or isinstance(a, ActionSpec) for a in out)


ALL_SPECS = (
    SPECS
    + [ActionSpec("PickupObject", c) for c in OBJECT_CLASSES]
    + [ActionSpec("PutObject", c, r) for c in OBJECT_CLASSES[:20] for r in ("Fridge", "CounterTop", "SinkBasin")]
)


@pytest.mark.parametrize("kind", ["tiny", "minilm", "t5"])
def test_text_actions_round_trip(kind, t5_dir):
    cfg = BackboneConfig(kind={"t5": f"hf:{t5_dir}"}.get(kind, kind))
    tok = build_tokenizer(cfg, [step_text(LANG, s) for s in ALL_SPECS] if kind == "tiny" else None)
    codec = TextActionCodec(tok, LANG)
    for s in ALL_SPECS:
        toks = codec.step_tokens(s)
        assert toks[-1] == codec.terminator_id and codec.stop_id not in toks
        assert codec.parse(toks) == s
    assert codec.parse(tok.encode("hello world.")) is None


def test_compact_actions_round_trip(tmp_path):
    vocab = ActionVocab(ALL_SPECS)
    vocab.save(tmp_path)
    loaded = ActionVocab.load(tmp_path)
    codec = CompactActionCodec(loaded)
    assert len(loaded) == len(vocab) == len(set(ALL_SPECS)) + ActionVocab.N_SPECIAL
    for s in ALL_SPECS:
        assert codec.parse(CompactActionCodec(vocab).step_tokens(s)) == s
    assert codec.parse((codec.stop_id,)) is None
    assert codec.step_tokens(ActionSpec("PickupObject", "NoSuchThing")) == (ActionVocab.UNK,)


@pytest.mark.parametrize("goal", ["", "match"])
def test_batched_decoding_equals_one_segment_at_a_time(goal, t5_dir):
    ex = _executor("compact", "tiny", t5_dir, goal)  # text mode decodes one segment at a time anyway
    obs = [synthetic_obs(2 + i, 20 + i, k_max=3 + i) for i in range(3)]  # different lengths and object counts
    descs = [DESCS[i % 2] for i in range(3)]
    assert ex.decode_segments(descs, obs, max_steps=5) == [ex.decode_segment(d, o, max_steps=5) for d, o in zip(descs, obs)]


def test_score_chunks_respect_the_token_budget():
    from sl3.models.executor.scoring import plan_chunks

    jobs = [(k, j) for k in range(4) for j in range(2)]
    lens = {(k, j): {0: 5, 1: 4, 2: 3, 3: 1}[k] for k, j in jobs}
    chunks = plan_chunks(jobs, lens, max_tokens=9)
    assert [job for c in chunks for job in c] == jobs  # every job once, in order
    assert all(len(c) == 1 or len(c) * max(lens[job] for job in c) <= 9 for c in chunks)
    assert plan_chunks(jobs[:1], lens, max_tokens=1) == [jobs[:1]]  # an oversized window still gets its chunk


def test_allowed_filter_rules_actions_out_of_compact_decoding(t5_dir):
    """`step(..., allowed=f)` never returns an action f rules out, and leaves the rest of the distribution
    as it was: the argmax among the allowed actions (or STOP)."""
    ex = _executor("compact", "tiny", t5_dir)
    obs = synthetic_obs(6, 3)
    only_nav = lambda spec: spec is None or spec.object_class is None  # noqa: E731 - None asks about STOP
    for sampled in (False, True):
        g = torch.Generator().manual_seed(0)
        st = ex.start(DESCS[0])
        for t in range(6):
            out, st = ex.step(st, obs[0][t], obs[1][t], obs[2][t], greedy=not sampled, generator=g, allowed=only_nav)
            if out.stop:
                break
            assert out.action is not None and out.action.object_class is None
    # greedy with the filter = the argmax of the unfiltered first-token distribution over allowed ids
    st = ex.start(DESCS[1])
    free, _ = ex.step(ex.fork(st), obs[0][0], obs[1][0], obs[2][0])
    out, _ = ex.step(st, obs[0][0], obs[1][0], obs[2][0], allowed=only_nav)
    ok = [ex.codec.stop_id] + [i + ex.codec.vocab.N_SPECIAL for i, s in enumerate(ex.codec.vocab.specs) if only_nav(s)]
    best = max(ok, key=lambda i: float(free.log_probs[i]))
    assert out.tokens == (best,)
    # STOP ruled out too: never chosen, the argmax among the allowed actions
    never_stop = lambda spec: spec is not None  # noqa: E731
    for t in range(6):
        free, _ = ex.step(ex.fork(st), obs[0][t], obs[1][t], obs[2][t])
        out, st = ex.step(st, obs[0][t], obs[1][t], obs[2][t], allowed=never_stop)
        assert not out.stop and out.action is not None
        assert out.tokens == (max(range(ex.codec.vocab.N_SPECIAL, ex.codec.size),
                                  key=lambda i: float(free.log_probs[i])),)


def _alignment_segments(n: int, m: int, max_len: int) -> set[tuple[int, int, int]]:
    """Brute force: every (start k, length - 1, description j) that some monotonic alignment of n actions to
    m descriptions, each segment 1..max_len actions, uses."""
    used: set[tuple[int, int, int]] = set()
    for cuts in itertools.combinations(range(1, n), m - 1):
        bounds = (0, *cuts, n)
        spans = [(bounds[j], bounds[j + 1]) for j in range(m)]
        if all(b - a <= max_len for a, b in spans):
            used.update((a, b - a - 1, j) for j, (a, b) in enumerate(spans))
    return used


@pytest.mark.parametrize(("n", "m", "big_l"), [(7, 3, 3), (6, 1, 6), (8, 4, 2), (9, 2, 5), (4, 4, 2)])
def test_feasible_jobs_cover_exactly_what_alignments_use(n, m, big_l):
    from sl3.models.executor.scoring import feasible_jobs

    used = _alignment_segments(n, m, big_l)
    jobs = feasible_jobs(n, m, big_l)
    assert {(k, j) for k, _, j in used} == set(jobs)
    for (k, j), w in jobs.items():  # the window reaches the longest used segment and no further
        assert w == max(l_ + 1 for kk, l_, jj in used if (kk, jj) == (k, j))


def test_feasible_only_scores_equal_the_full_scores_where_an_alignment_can_use_them(t5_dir):
    from sl3.segmentation.dp import max_alignment

    ex = _executor("compact", "tiny", t5_dir)
    n, big_l = 7, 4  # two descriptions: 7 actions cut as 3+4 or 4+3 only
    acts = random_actions(n, 3)
    obs = synthetic_obs(n + 1, 4)
    full = ex.score_segments(DESCS, acts, obs, max_len=big_l)
    pruned = ex.score_segments(DESCS, acts, obs, max_len=big_l, feasible_only=True)
    used = _alignment_segments(n, len(DESCS), big_l)
    for k, l_, j in used:
        assert abs(float(pruned[k, l_, j]) - float(full[k, l_, j])) < 1e-5
    a = max_alignment(full[None], [n], [len(DESCS)], max_len=big_l)
    b = max_alignment(pruned[None], [n], [len(DESCS)], max_len=big_l)
    assert a.boundaries(0) == b.boundaries(0)
    assert abs(float(a.score[0]) - float(b.score[0])) < 1e-5
