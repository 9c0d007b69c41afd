"""Class-balanced pi_E training (`optim.action_balance`): the weights, the weighted likelihood against a
token-by-token reference, and `fit` training on the weighted objective while measuring dev by eq. 1."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest
import torch

from sl3.models.config import BackboneConfig, ExecutorConfig
from sl3.models.executor import Executor
from sl3.train.action_balance import balance_weights, executor_token_weights, target_token_counts
from sl3.train.checkpoint import MetricsLog
from sl3.train.config import preset_config
from sl3.train.distributed import World
from sl3.train.examples import SegmentExample
from sl3.train.fit import FitSettings, fit
from sl3.train.likelihoods import executor_ll
from tests.models.conftest import LANG, OBS_DIM, SPECS, STATE_DIM, random_actions, synthetic_obs

DESCS = ["Go to the fridge", "pick up the apple"]


def _executor() -> Executor:
    torch.manual_seed(0)
    cfg = ExecutorConfig(backbone=BackboneConfig(d_model=16, n_heads=2, d_ff=32), action_mode="compact",
                         obs_dim=OBS_DIM, state_dim=STATE_DIM)
    return Executor(cfg, texts=DESCS, specs=SPECS, language=LANG)


def test_weights_are_one_at_alpha_zero_and_equalise_totals_at_one() -> None:
    counts = Counter({4: 60, 5: 30, 2: 10})
    assert torch.equal(balance_weights(counts, 0.0, 8), torch.ones(8))
    w = balance_weights(counts, 1.0, 8)
    totals = {c: n * float(w[c]) for c, n in counts.items()}
    assert max(totals.values()) == pytest.approx(min(totals.values()))
    # the mean weight over the counted tokens is 1: the loss keeps eq. 1's scale
    assert sum(totals.values()) == pytest.approx(sum(counts.values()))
    assert float(w[0]) == 1.0 and float(w[7]) == 1.0  # ids never seen are left alone
    half = balance_weights(counts, 0.5, 8)
    assert float(half[2]) > float(half[5]) > float(half[4])  # rarer ids weigh more
    with pytest.raises(ValueError, match="alpha"):
        balance_weights(counts, 1.5, 8)


def test_counts_cover_every_action_token_and_one_stop_per_segment() -> None:
    ex = _executor()
    segs = [random_actions(5, s) for s in range(4)]
    counts = target_token_counts(ex, segs)
    assert counts[ex.codec.stop_id] == 4
    assert sum(counts.values()) == 4 * 5 + 4
    assert executor_token_weights(ex, segs, 0.0) is None
    assert torch.equal(executor_token_weights(ex, [], 0.5), torch.ones(ex.codec.stop_id + 1))  # nothing to fit


def test_weighted_log_likelihood_equals_the_token_by_token_sum() -> None:
    ex = _executor().eval()
    actions = [random_actions(4, 1), random_actions(2, 2)]
    obs = [synthetic_obs(5, 3), synthetic_obs(3, 4)]
    weights = torch.rand(ex.codec.size) + 0.5
    with torch.no_grad():
        lp, tgt, mask = ex.token_log_probs(DESCS, actions, obs)
        got = ex.log_likelihood(DESCS, actions, obs, token_weights=weights)
        plain = ex.log_likelihood(DESCS, actions, obs)
        ones = ex.log_likelihood(DESCS, actions, obs, token_weights=torch.ones(ex.codec.size))
    for b in range(2):
        ref = sum(float(weights[int(tgt[b, t])]) * float(lp[b, t]) for t in range(tgt.shape[1]) if mask[b, t])
        assert float(got[b]) == pytest.approx(ref, rel=1e-5)
    assert torch.allclose(ones, plain)


class _Store:
    """Observations by (episode, start, length), as the domain's store serves them."""

    def __init__(self) -> None:
        self.obs = {f"e{i}": synthetic_obs(12, i) for i in range(6)}

    def segment(self, episode_id: str, start: int, n: int):  # noqa: ANN201
        f, m, s = self.obs[episode_id]
        return f[start : start + n + 1], m[start : start + n + 1], s[start : start + n + 1]


def _examples(k: int, offset: int) -> list[SegmentExample]:
    return [SegmentExample(DESCS[i % 2], tuple(random_actions(3 + i % 4, offset + i)), f"e{i % 6}", i % 5)
            for i in range(k)]


def test_fit_trains_on_the_weighted_objective_and_measures_dev_by_eq_1(tmp_path: Path) -> None:
    train, dev = _examples(24, 0), _examples(8, 100)
    settings = FitSettings(lr=1e-2, weight_decay=0.0, batch_size=8, max_epochs=2, patience=5, seed=0)
    store = _Store()
    fitted = {}
    for name, alpha in (("plain", 0.0), ("balanced", 1.0)):
        ex = _executor()
        weights = executor_token_weights(ex, [x.actions for x in train], alpha)
        log = MetricsLog(tmp_path / f"{name}.jsonl")
        summary = fit(ex, executor_ll(store, weights), train, dev, settings, "pi_E", log, World(), "it1.update")
        with torch.no_grad():
            dev_nll = float(-executor_ll(store)(ex, dev).sum()) / len(dev)
        # the best dev figure is eq. 1's NLL of the kept weights, whatever was fit
        assert summary["best_dev"] == pytest.approx(dev_nll, rel=1e-4)
        fitted[name] = [json.loads(x) for x in (tmp_path / f"{name}.jsonl").read_text().splitlines()]
    # the weighted run fit something else: its training losses differ from the plain run's
    assert fitted["plain"][0]["train_nll"] != pytest.approx(fitted["balanced"][0]["train_nll"], rel=1e-3)


def test_the_config_field_is_range_checked() -> None:
    from sl3.errors import UsageError

    assert preset_config("micro", {"optim.action_balance": 0.5}).optim.action_balance == 0.5
    with pytest.raises(UsageError, match="optim.action_balance"):
        preset_config("micro", {"optim.action_balance": 2.0}).validate()
