"""Fitting a model: length-bucketed batches (every example once an epoch, reproducible, far less padding than
random) and mixed precision (refused where it cannot run; bf16 training and scoring on the CPU stay close to
fp32, the device-agnostic half of the GPU path; fp16 is exercised only on CUDA)."""

from __future__ import annotations

import dataclasses
import json
import os
import random
import signal
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

from sl3.errors import Stopped, UsageError
from sl3.models.config import BackboneConfig, ExecutorConfig
from sl3.models.executor import Executor
from sl3.train.config import preset_config
from sl3.train.distributed import World
from sl3.train.examples import executor_ll
from sl3.train.fit import FitSettings, autocast, bucketed_batches, fit, grad_scaler, padded_fraction, random_batches
from sl3.train.rundir import LEGACY_EPOCH_KEYS, EpochCheckpoints, MetricsLog
from sl3.train.stop import stop_on_signals

from ..models.conftest import LANG, OBS_DIM, SPECS, STATE_DIM, random_actions, synthetic_obs


def _sizes(n: int = 1000, seed: int = 0) -> list[int]:
    rng = random.Random(seed)  # like ALFRED's segments: mostly short, a long tail to 40
    return [min(40, 1 + int(rng.expovariate(1 / 6))) for _ in range(n)]


def test_every_example_once_and_batch_sizes_bounded():
    sizes = _sizes()
    batches = bucketed_batches(sizes, 32, torch.Generator().manual_seed(1), pool_batches=5)
    flat = [i for b in batches for i in b]
    assert sorted(flat) == list(range(len(sizes)))
    assert all(1 <= len(b) <= 32 for b in batches)


def test_same_generator_seed_same_batches_and_new_seed_new_order():
    sizes = _sizes()
    a = bucketed_batches(sizes, 16, torch.Generator().manual_seed(3))
    b = bucketed_batches(sizes, 16, torch.Generator().manual_seed(3))
    c = bucketed_batches(sizes, 16, torch.Generator().manual_seed(4))
    assert a == b
    assert a != c


def test_bucketing_pads_much_less_than_random_batches():
    sizes = _sizes()
    gen = torch.Generator().manual_seed(0)
    rand = padded_fraction(sizes, random_batches(len(sizes), 32, gen))
    buck = padded_fraction(sizes, bucketed_batches(sizes, 32, gen))
    assert rand > 0.5  # most of a random batch is padding on such sizes
    assert buck < 0.1


def test_random_batches_are_the_permutation_cut_in_order():
    # the path of runs trained before bucketing: the same draws as the code it replaced
    gen_a, gen_b = torch.Generator().manual_seed(7), torch.Generator().manual_seed(7)
    order = torch.randperm(70, generator=gen_b).tolist()
    assert random_batches(70, 32, gen_a) == [order[0:32], order[32:64], order[64:70]]


def test_bad_batch_size_is_refused():
    with pytest.raises(ValueError, match="batch_size"):
        bucketed_batches([1, 2], 0, torch.Generator())


def test_unknown_and_unavailable_precisions_are_one_line_errors():
    with pytest.raises(UsageError, match="precision='fp8'"):
        preset_config("micro", extra_args=["--optim.precision=fp8"])
    with pytest.raises(UsageError, match="fp16 needs a CUDA device"):
        preset_config("micro", extra_args=["--optim.precision=fp16"])
    assert preset_config("micro", extra_args=["--optim.precision=bf16"]).optim.precision == "bf16"
    assert grad_scaler("bf16", "cpu") is None and grad_scaler("fp32", "cpu") is None


@dataclass(frozen=True)
class _Seg:
    description: str
    actions: tuple
    episode_id: str
    start: int


class _Store:
    def __init__(self, n: int):
        self.obs = synthetic_obs(n + 1, 5)

    def segment(self, episode_id, start, n_actions):
        f, m, s = self.obs
        idx = torch.arange(start, start + n_actions + 1).clamp(max=f.shape[0] - 1)
        return f[idx], m[idx], s[idx]


def _executor(dropout: float = 0.0) -> Executor:
    torch.manual_seed(0)
    cfg = ExecutorConfig(backbone=BackboneConfig(d_model=32, n_heads=2, d_ff=64, dropout=dropout),
                         action_mode="compact", obs_dim=OBS_DIM, state_dim=STATE_DIM)
    return Executor(cfg, texts=["go to the fridge", "open it"], specs=SPECS, language=LANG)


def test_bf16_scores_and_likelihoods_are_close_to_fp32():
    ex = _executor().eval()
    acts = random_actions(8, 2)
    obs = synthetic_obs(9, 3)
    full = ex.score_segments(["go to the fridge", "open it"], acts, obs, max_len=4)
    with autocast("bf16", "cpu"):
        low = ex.score_segments(["go to the fridge", "open it"], acts, obs, max_len=4)
    assert low.dtype == torch.float32
    finite = torch.isfinite(full)
    assert torch.equal(finite, torch.isfinite(low))
    torch.testing.assert_close(low[finite], full[finite], rtol=0.05, atol=0.3)


def test_bf16_fit_lowers_the_loss_like_fp32(tmp_path):
    acts = random_actions(30, 4)
    store = _Store(30)
    train = [_Seg("go to the fridge" if i % 2 else "open it", tuple(acts[i : i + 3]), "e", i) for i in range(0, 27, 3)]
    fn = executor_ll(store)
    results = {}
    for precision in ("fp32", "bf16"):
        ex = _executor()
        before = float(-fn(ex.eval(), train).sum().detach())
        log = MetricsLog(tmp_path / f"{precision}.jsonl")
        fit(ex, fn, train, train, FitSettings(lr=3e-3, weight_decay=0.0, batch_size=4, max_epochs=6, patience=6,
                                              seed=0, precision=precision), "pi_E", log, World(), "test")
        after = float(-fn(ex.eval(), train).sum().detach())
        results[precision] = (before, after)
    for before, after in results.values():
        assert after < 0.8 * before
    assert results["bf16"][1] == pytest.approx(results["fp32"][1], rel=0.25)


# ------------------------------------------------------------------------------------------ inside an epoch


def _fit_setup(tmp_path: Path, name: str):
    """Dropout on (the resumed stream must match), 10 segments in batches of 2: 5 batches an epoch."""
    acts = random_actions(40, 4)
    store = _Store(40)
    train = [_Seg("go to the fridge" if i % 2 else "open it", tuple(acts[i : i + 3 + i % 2]), "e", i)
             for i in range(0, 30, 3)]
    settings = FitSettings(lr=3e-3, weight_decay=0.0, batch_size=2, max_epochs=3, patience=3, seed=5)
    return train, executor_ll(store), settings, EpochCheckpoints(tmp_path / name), MetricsLog(tmp_path / f"{name}.jsonl")


def _fitted(tmp_path: Path, name: str = "whole", settings_change: dict | None = None):
    train, fn, settings, ck, log = _fit_setup(tmp_path, name)
    ex = _executor(dropout=0.2)
    fit(ex, fn, train, train[:4], dataclasses.replace(settings, **(settings_change or {})), "pi_E", log, World(),
        "test", ck)
    return ex, log


def _records(log: MetricsLog) -> list[dict]:
    return [json.loads(line) for line in log.path.read_text().splitlines()]


def _epochs(log: MetricsLog) -> list[tuple]:
    return [(r["epoch"], r["train_nll"], r["dev_nll"]) for r in _records(log) if "train_nll" in r]


def _training_calls(fn, on_call: int, act):
    """`fn` that runs `act()` as its `on_call`-th call in training mode (dev objective calls are not counted)."""
    calls = {"n": 0}

    def wrapped(model, examples):
        if model.training:
            calls["n"] += 1
            if calls["n"] == on_call:
                act()
        return fn(model, examples)

    wrapped.size = fn.size
    return wrapped


def _same_weights(a, b) -> None:
    sa, sb = a.state_dict(), b.state_dict()
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), f"{k} differs from the uninterrupted fit's"


def test_a_stop_inside_an_epoch_checkpoints_that_batch_and_resumes_to_the_uninterrupted_fit(tmp_path):
    whole, whole_log = _fitted(tmp_path)
    train, fn, settings, ck, log = _fit_setup(tmp_path, "stopped")
    settings = dataclasses.replace(settings, checkpoint_minutes=0.0)  # no timed checkpoint: the stop writes it
    ex = _executor(dropout=0.2)
    # SIGTERM during the 7th step (epoch 2, batch 2): the step ends, is checkpointed, then the fit stops
    stop = _training_calls(fn, 7, lambda: os.kill(os.getpid(), signal.SIGTERM))
    with pytest.raises(Stopped), stop_on_signals("resume"):
        fit(ex, stop, train, train[:4], settings, "pi_E", log, World(), "test", ck)
    saved = ck.load("pi_E")
    assert (saved["epoch"], saved["batch"], saved["finished"]) == (1, 2, False)
    assert saved["partial"]["done"] == 4  # two batches of two segments in epoch 2 so far
    resumed = _executor(dropout=0.2)
    fit(resumed, fn, train, train[:4], settings, "pi_E", log, World(), "test", ck)
    _same_weights(whole, resumed)
    assert _epochs(log) == _epochs(whole_log)  # epoch 2's loss counts the batches before the stop
    events = [r for r in _records(log) if r.get("event") == "resumed"]
    assert [(r["epoch"], r["batch"]) for r in events] == [(1, 2)]


def test_a_kill_inside_an_epoch_resumes_from_the_last_timed_checkpoint(tmp_path):
    whole, _ = _fitted(tmp_path)
    train, fn, settings, ck, log = _fit_setup(tmp_path, "killed")
    settings = dataclasses.replace(settings, checkpoint_minutes=1e-9)  # every batch is due

    def die() -> None:
        raise RuntimeError("killed")  # like SIGKILL: nothing runs after it, the last timed checkpoint stands

    with pytest.raises(RuntimeError, match="killed"):
        fit(_executor(dropout=0.2), _training_calls(fn, 14, die), train, train[:4], settings, "pi_E", log, World(),
            "test", ck)
    saved = ck.load("pi_E")
    assert (saved["epoch"], saved["batch"]) == (2, 3)  # epoch 3's batches 1-3 were done and checkpointed
    resumed = _executor(dropout=0.2)
    fit(resumed, fn, train, train[:4], settings, "pi_E", log, World(), "test", ck)
    _same_weights(whole, resumed)


def test_a_checkpoint_written_before_in_epoch_checkpoints_resumes_at_its_epoch(tmp_path):
    whole, _ = _fitted(tmp_path)
    train, fn, settings, ck, log = _fit_setup(tmp_path, "legacy")
    # an epoch-2 checkpoint in the layout of runs trained before this change, from a fit stopped after epoch 2
    with pytest.raises(RuntimeError):
        fit(_executor(dropout=0.2), _training_calls(fn, 11, lambda: (_ for _ in ()).throw(RuntimeError())),
            train, train[:4], dataclasses.replace(settings, checkpoint_minutes=0.0), "pi_E", log, World(), "test", ck)
    state = torch.load(ck.path("pi_E"), weights_only=True)
    assert (state["epoch"], state["batch"]) == (2, 0)
    torch.save({k: state[k] for k in LEGACY_EPOCH_KEYS}, ck.path("pi_E"))
    resumed = _executor(dropout=0.2)
    fit(resumed, fn, train, train[:4], settings, "pi_E", log, World(), "test", ck)
    _same_weights(whole, resumed)


def test_checkpoints_inside_epochs_change_no_weight(tmp_path):
    every_batch, _ = _fitted(tmp_path, "every", {"checkpoint_minutes": 1e-9})
    never, _ = _fitted(tmp_path, "never", {"checkpoint_minutes": 0.0})
    _same_weights(every_batch, never)


def test_a_fit_capped_at_the_epoch_it_keeps_has_the_same_weights(tmp_path):
    """The property `optim.refit_epochs` relies on: a fit keeps its best epoch's weights, and epoch e's weights
    do not depend on how many epochs follow, so capping max_epochs at the kept epoch changes no weight. The dev
    objective is made worse every epoch (a penalty on top of the true one), so the uncapped fit keeps epoch 1
    and runs two more."""
    train, fn, settings, _, _ = _fit_setup(tmp_path, "unused")
    batches_per_epoch = 5

    def worse_each_epoch(model, examples):  # noqa: ANN001, ANN202
        if model.training:
            worse_each_epoch.calls += 1
            return fn(model, examples)
        return fn(model, examples) - 100.0 * (worse_each_epoch.calls // batches_per_epoch)

    worse_each_epoch.size = fn.size
    runs = {}
    for name, epochs in (("uncapped", 3), ("capped", 1)):
        worse_each_epoch.calls = 0
        log = MetricsLog(tmp_path / f"{name}.jsonl")
        ex = _executor(dropout=0.2)
        out = fit(ex, worse_each_epoch, train, train[:4], dataclasses.replace(settings, max_epochs=epochs),
                  "pi_E", log, World(), "test")
        runs[name] = (ex, out, [r["best"] for r in _records(log) if "train_nll" in r])
    assert runs["uncapped"][2] == [True, False, False] and runs["uncapped"][1]["epochs"] == 3
    assert runs["capped"][2] == [True] and runs["capped"][1]["best_dev"] == runs["uncapped"][1]["best_dev"]
    _same_weights(runs["uncapped"][0], runs["capped"][0])
